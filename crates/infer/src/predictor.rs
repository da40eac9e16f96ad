//! A trained network in memory: input preparation for an image of any size, the forward
//! pass, decoding and post-processing, with the time of each part.

use crate::InferError;
use crate::weights::resolve_weights;
use burn::module::Module;
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::RgbImage;
use mtgrasp_model::{
    Device, InputTransform, ModelConfig, MultiTaskNet, decode, prepare_chw, stack_inputs,
};
use mtgrasp_scene::{PostprocessConfig, Scene, postprocess};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Where the time of one prediction went.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Resampling and normalising the input.
    pub preprocess: Duration,
    /// The network's forward pass (until its outputs are read back).
    pub network: Duration,
    /// Decoding, NMS, pairing, relations.
    pub postprocess: Duration,
}

impl Timings {
    /// All three.
    pub fn total(&self) -> Duration {
        self.preprocess + self.network + self.postprocess
    }
}

/// A network ready for inference, with its post-processing.
pub struct Predictor {
    net: MultiTaskNet,
    device: Device,
    /// Post-processing applied to the decoded detections.
    pub postprocess: PostprocessConfig,
}

impl Predictor {
    /// Wraps a network (its inference copy is taken: batch norm uses running statistics;
    /// an autodiff device is unwrapped).
    pub fn new(net: &MultiTaskNet, device: Device, postprocess: PostprocessConfig) -> Self {
        Self {
            net: net.valid(),
            device: device.without_autodiff(),
            postprocess,
        }
    }

    /// Loads the weights `path` names (see [`resolve_weights`]) onto `device`; also
    /// returns the weights file used.
    pub fn load(
        path: &Path,
        device: Device,
        postprocess: PostprocessConfig,
    ) -> Result<(Self, PathBuf), InferError> {
        let file = resolve_weights(path)?;
        let net = MultiTaskNet::load(&file, &device)?;
        Ok((
            Self {
                net,
                device,
                postprocess,
            },
            file,
        ))
    }

    /// The network's configuration.
    pub fn config(&self) -> &ModelConfig {
        self.net.config()
    }

    /// Runs prepared inputs (`[channels, size, size]` buffers with the transforms that
    /// made them, e.g. by [`mtgrasp_model::prepare_chw`]) as one batch; returns each
    /// image's scene in its own pixels, and the network and post-processing times of the
    /// whole batch.
    pub fn run_prepared(
        &self,
        inputs: &[Vec<f32>],
        transforms: &[InputTransform],
    ) -> Result<(Vec<Scene>, Duration, Duration), InferError> {
        if inputs.len() != transforms.len() {
            return Err(InferError::Invalid(format!(
                "{} inputs but {} transforms",
                inputs.len(),
                transforms.len()
            )));
        }
        let cfg = self.net.config();
        let t0 = Instant::now();
        let x = stack_inputs(inputs, cfg, &self.device)?;
        let out = self.net.forward(x)?;
        // Decoding reads the outputs back, which is where a lazy backend finishes its
        // work; count the read-back as network time.
        let min_score = self
            .postprocess
            .object_score_threshold
            .min(self.postprocess.grasp_score_threshold);
        let dets = decode(&out, cfg, min_score)?;
        let t1 = Instant::now();
        let scenes = dets
            .iter()
            .zip(transforms)
            .map(|(d, t)| {
                let d = d.to_image(t);
                postprocess(&d.objects, &d.grasps, &cfg.classes, &self.postprocess)
            })
            .collect::<Result<Vec<Scene>, _>>()?;
        Ok((scenes, t1 - t0, t1.elapsed()))
    }

    /// Predicts one image of any size with the transform the configuration prescribes at
    /// prediction time (letterbox, or the centred Cornell crop), outputs mapped back to
    /// the image's pixels. `depth` is required when the input mode uses it, and must have
    /// the image's size.
    pub fn predict(
        &self,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<(Scene, Timings), InferError> {
        let cfg = self.net.config();
        let t0 = Instant::now();
        let (w, h) = rgb.dimensions();
        let transform = InputTransform::for_image(w, h, cfg);
        let input = prepare_chw(rgb, depth, &transform, cfg)?;
        let preprocess = t0.elapsed();
        let (mut scenes, network, post) = self.run_prepared(&[input], &[transform])?;
        let scene = scenes
            .pop()
            .ok_or_else(|| InferError::Invalid("the network returned no output".into()))?;
        Ok((
            scene,
            Timings {
                preprocess,
                network,
                postprocess: post,
            },
        ))
    }
}
