//! Running a trained network on images: input preparation, forward pass, decoding,
//! post-processing, with the time of each part.

use crate::TrainError;
use crate::checkpoint::{MODEL_FILE, checkpoint_dir};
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

/// The weights file meant by `--weights`: a `.safetensors` file, a checkpoint folder
/// holding `model.safetensors`, or a run folder (its `checkpoints/best`, else
/// `checkpoints/last`).
pub fn resolve_weights(path: &Path) -> Result<PathBuf, TrainError> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.exists() {
        return Err(TrainError::file(
            path,
            "weights not found (no such file or folder)",
        ));
    }
    let candidates = [
        path.join(MODEL_FILE),
        checkpoint_dir(path, "best").join(MODEL_FILE),
        checkpoint_dir(path, "last").join(MODEL_FILE),
    ];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        TrainError::file(
            path,
            format!(
                "no weights in this folder (looked for {MODEL_FILE}, checkpoints/best/{MODEL_FILE}, checkpoints/last/{MODEL_FILE})"
            ),
        )
    })
}

/// A network ready for inference, with its post-processing.
pub struct Predictor {
    net: MultiTaskNet,
    device: Device,
    /// Post-processing applied to the decoded detections.
    pub postprocess: PostprocessConfig,
}

impl Predictor {
    /// Wraps a network (its inference copy is taken: batch norm uses running statistics).
    pub fn new(net: &MultiTaskNet, device: Device, postprocess: PostprocessConfig) -> Self {
        Self {
            net: net.valid(),
            device: device.without_autodiff(),
            postprocess,
        }
    }

    /// Loads the weights `path` names (see [`resolve_weights`]) onto `device`.
    pub fn load(
        path: &Path,
        device: Device,
        postprocess: PostprocessConfig,
    ) -> Result<(Self, PathBuf), TrainError> {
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
    /// made them) as one batch; returns each image's scene in its own pixels, and the
    /// network and post-processing times of the whole batch.
    pub fn run_prepared(
        &self,
        inputs: &[Vec<f32>],
        transforms: &[InputTransform],
    ) -> Result<(Vec<Scene>, Duration, Duration), TrainError> {
        let (views, network, post) = self.run_prepared_views(inputs, transforms, &[])?;
        let scenes = views
            .into_iter()
            .filter_map(|v| v.into_iter().next())
            .collect();
        Ok((scenes, network, post))
    }

    /// As [`Predictor::run_prepared`], post-processing each image's detections with
    /// [`Predictor::postprocess`] and then with each of `extra` (e.g. the higher thresholds
    /// a robot acts on): `result[image][0]` is the main scene, `result[image][1 + k]` the
    /// scene of `extra[k]`. Decoding keeps what the lowest of all thresholds keeps.
    pub fn run_prepared_views(
        &self,
        inputs: &[Vec<f32>],
        transforms: &[InputTransform],
        extra: &[PostprocessConfig],
    ) -> Result<(Vec<Vec<Scene>>, Duration, Duration), TrainError> {
        let cfg = self.net.config();
        let t0 = Instant::now();
        let x = stack_inputs(inputs, cfg, &self.device)?;
        let out = self.net.forward(x)?;
        // Decoding reads the outputs back, which is where a lazy backend finishes its
        // work; count the read-back as network time.
        let configs: Vec<&PostprocessConfig> =
            std::iter::once(&self.postprocess).chain(extra).collect();
        let min_score = configs
            .iter()
            .map(|c| c.object_score_threshold.min(c.grasp_score_threshold))
            .fold(f32::INFINITY, f32::min);
        let dets = decode(&out, cfg, min_score)?;
        let t1 = Instant::now();
        let mut scenes = Vec::with_capacity(dets.len());
        for (d, t) in dets.iter().zip(transforms) {
            let d = d.to_image(t);
            let views = configs
                .iter()
                .map(|c| postprocess(&d.objects, &d.grasps, &cfg.classes, c))
                .collect::<Result<Vec<Scene>, _>>()?;
            scenes.push(views);
        }
        Ok((scenes, t1 - t0, t1.elapsed()))
    }

    /// Predicts one image of any size: the transform the configuration prescribes at
    /// prediction time (letterbox, or the centred crop), outputs mapped back to the
    /// image's pixels. `depth` is required when the input mode uses it.
    pub fn predict(
        &self,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<(Scene, Timings), TrainError> {
        let (views, timings) = self.predict_views(rgb, depth, &[])?;
        let scene = views
            .into_iter()
            .next()
            .ok_or_else(|| TrainError::Run("the network returned no output".into()))?;
        Ok((scene, timings))
    }

    /// As [`Predictor::predict`], with the extra post-processing views of
    /// [`Predictor::run_prepared_views`]: `[main scene, scene of extra[0], ...]`.
    pub fn predict_views(
        &self,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
        extra: &[PostprocessConfig],
    ) -> Result<(Vec<Scene>, Timings), TrainError> {
        let cfg = self.net.config();
        let t0 = Instant::now();
        let (w, h) = rgb.dimensions();
        let transform = InputTransform::for_image(w, h, cfg);
        let input = prepare_chw(rgb, depth, &transform, cfg)?;
        let preprocess = t0.elapsed();
        let (mut views, network, post) = self.run_prepared_views(&[input], &[transform], extra)?;
        let views = views
            .pop()
            .ok_or_else(|| TrainError::Run("the network returned no output".into()))?;
        Ok((
            views,
            Timings {
                preprocess,
                network,
                postprocess: post,
            },
        ))
    }
}
