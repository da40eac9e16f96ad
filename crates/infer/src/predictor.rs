//! A trained network in memory: input preparation for an image of any size, the forward
//! pass, decoding and post-processing, with the time of each part.

use crate::InferError;
use crate::calibration::Calibration;
use crate::weights::resolve_weights;
use burn::module::Module;
#[cfg(feature = "ort")]
use burn::tensor::TensorData;
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::RgbImage;
#[cfg(feature = "ort")]
use mtgrasp_model::Tensor;
use mtgrasp_model::{
    Detections, Device, HeadOutputs, InputTransform, ModelConfig, MultiTaskNet, decode,
    prepare_chw, stack_inputs,
};
use mtgrasp_scene::{Gates, PostprocessConfig, Scene, postprocess};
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

/// Which engine runs the forward pass; everything after it (decoding, post-processing,
/// planning) is the same code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The burn network on its device (`--device`). The default.
    #[default]
    Burn,
    /// The network exported to ONNX in memory and run by ONNX Runtime on the CPU, with
    /// this many intra-op threads (`None`: one per core). Needs the cargo feature `ort`
    /// and the ONNX Runtime library at run time.
    Ort {
        /// Intra-op threads.
        threads: Option<usize>,
    },
}

impl std::str::FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "burn" => Ok(Self::Burn),
            "ort" => Ok(Self::Ort { threads: None }),
            _ => Err(format!("unknown backend {s:?}: use burn or ort")),
        }
    }
}

/// A network ready for inference, with its post-processing.
pub struct Predictor {
    net: MultiTaskNet,
    device: Device,
    #[cfg(feature = "ort")]
    ort: Option<mtgrasp_onnx::runtime::OrtNetwork>,
    /// Post-processing applied to the decoded detections.
    pub postprocess: PostprocessConfig,
    /// The thresholds chosen for this network (`calibration.toml` beside its weights).
    calibration: Option<Calibration>,
}

impl Predictor {
    /// Wraps a network (its inference copy is taken: batch norm uses running statistics;
    /// an autodiff device is unwrapped). Batch norm stays a layer of its own: folded into
    /// the convolutions ([`MultiTaskNet::fold_batch_norm`]) it measured no faster on
    /// burn-flex 0.22 (`mtgrasp bench` times both).
    pub fn new(net: &MultiTaskNet, device: Device, postprocess: PostprocessConfig) -> Self {
        Self {
            net: net.valid(),
            device: device.without_autodiff(),
            #[cfg(feature = "ort")]
            ort: None,
            postprocess,
            calibration: None,
        }
    }

    /// Runs the forward pass with `backend` from now on. [`Backend::Ort`] exports the
    /// network and opens it in ONNX Runtime; it fails with a message saying how to get
    /// the library when it is missing, or how to build mtgrasp with it.
    pub fn with_backend(self, backend: Backend) -> Result<Self, InferError> {
        match backend {
            #[cfg(feature = "ort")]
            Backend::Burn => Ok(Self { ort: None, ..self }),
            #[cfg(not(feature = "ort"))]
            Backend::Burn => Ok(self),
            #[cfg(feature = "ort")]
            Backend::Ort { threads } => {
                let ort = mtgrasp_onnx::runtime::OrtNetwork::new(&self.net, threads)
                    .map_err(|e| InferError::Invalid(e.to_string()))?;
                Ok(Self {
                    ort: Some(ort),
                    ..self
                })
            }
            #[cfg(not(feature = "ort"))]
            Backend::Ort { .. } => Err(InferError::Invalid(
                "--backend ort: this mtgrasp was built without ONNX Runtime support; \
                 rebuild it with `cargo build --release --features ort` (the library itself \
                 is loaded at run time: `pip install onnxruntime`, then ORT_DYLIB_PATH)"
                    .into(),
            )),
        }
    }

    /// The backend in use.
    pub fn backend(&self) -> &'static str {
        #[cfg(feature = "ort")]
        if self.ort.is_some() {
            return "ort";
        }
        "burn"
    }

    /// The forward pass of a prepared batch with the chosen backend.
    fn forward(&self, inputs: &[Vec<f32>]) -> Result<HeadOutputs, InferError> {
        #[cfg(feature = "ort")]
        if let Some(ort) = &self.ort {
            let cfg = self.net.config();
            let (c, s) = (cfg.input.mode.channels(), cfg.input.size);
            let per = c * s * s;
            if let Some(bad) = inputs.iter().find(|x| x.len() != per) {
                return Err(InferError::Invalid(format!(
                    "a prepared input has {} values, the network takes {per} ({c}x{s}x{s})",
                    bad.len()
                )));
            }
            let x: Vec<f32> = inputs.concat();
            let outs = ort
                .run(x, [inputs.len(), c, s, s])
                .map_err(|e| InferError::Invalid(e.to_string()))?;
            let flex = Device::flex();
            let mut tensors: Vec<Tensor<4>> = outs
                .into_iter()
                .map(|(dims, v)| Tensor::from_data(TensorData::new(v, dims), &flex))
                .collect();
            let gd = tensors.split_off(self.net.od_heads.len().min(tensors.len()));
            return Ok(HeadOutputs { od: tensors, gd });
        }
        let x = stack_inputs(inputs, self.net.config(), &self.device)?;
        Ok(self.net.forward(x)?)
    }

    /// Loads the weights `path` names (see [`resolve_weights`]) onto `device`; also
    /// returns the weights file used. A [`Calibration`] beside the weights file
    /// (`calibration.toml`) sets `postprocess.relation_score_threshold` and is kept
    /// ([`Predictor::calibration`]); a calibration file that cannot be used is an error.
    pub fn load(
        path: &Path,
        device: Device,
        mut postprocess: PostprocessConfig,
    ) -> Result<(Self, PathBuf), InferError> {
        let file = resolve_weights(path)?;
        let calibration = Calibration::for_weights(&file)?;
        if let Some(c) = &calibration {
            postprocess.relation_score_threshold = c.relation_score_threshold;
        }
        let net = MultiTaskNet::load(&file, &device)?;
        Ok((
            Self {
                net,
                device,
                #[cfg(feature = "ort")]
                ort: None,
                postprocess,
                calibration,
            },
            file,
        ))
    }

    /// The thresholds chosen for this network, when its weights came with a
    /// `calibration.toml`.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// The gates to plan with: the calibration's, else the default
    /// ([`mtgrasp_scene::DEFAULT_MIN_SCORE`] for objects and grasps).
    pub fn gates(&self) -> Gates {
        self.calibration
            .as_ref()
            .map_or_else(Gates::default, Calibration::gates)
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
        let t0 = Instant::now();
        let dets = self.detect_prepared(inputs, transforms)?;
        let t1 = Instant::now();
        let classes = &self.net.config().classes;
        let scenes = dets
            .iter()
            .map(|d| postprocess(&d.objects, &d.grasps, classes, &self.postprocess))
            .collect::<Result<Vec<Scene>, _>>()?;
        Ok((scenes, t1 - t0, t1.elapsed()))
    }

    /// The decoded detections of prepared inputs in each image's own pixels, before
    /// post-processing (what [`Predictor::run_prepared`] post-processes); detections
    /// scoring below the lower of the two post-processing score thresholds are left out.
    pub fn detect_prepared(
        &self,
        inputs: &[Vec<f32>],
        transforms: &[InputTransform],
    ) -> Result<Vec<Detections>, InferError> {
        if inputs.len() != transforms.len() {
            return Err(InferError::Invalid(format!(
                "{} inputs but {} transforms",
                inputs.len(),
                transforms.len()
            )));
        }
        let cfg = self.net.config();
        // Decoding reads the outputs back, which is where a lazy backend finishes its
        // work; count the read-back as network time.
        let out = self.forward(inputs)?;
        let min_score = self
            .postprocess
            .object_score_threshold
            .min(self.postprocess.grasp_score_threshold);
        let dets = decode(&out, cfg, min_score)?;
        Ok(dets
            .iter()
            .zip(transforms)
            .map(|(d, t)| d.to_image(t))
            .collect())
    }

    /// One image's decoded detections in its own pixels, before post-processing, with
    /// the transform [`Predictor::predict`] uses (for sweeping post-processing settings
    /// over one forward pass: `mtgrasp calibrate`).
    pub fn detect(
        &self,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<Detections, InferError> {
        let cfg = self.net.config();
        let transform = InputTransform::for_frame(rgb, depth, cfg);
        let input = prepare_chw(rgb, depth, &transform, cfg)?;
        self.detect_prepared(&[input], &[transform])?
            .pop()
            .ok_or_else(|| InferError::Invalid("the network returned no output".into()))
    }

    /// Predicts one image of any size with the transform the configuration prescribes at
    /// prediction time (letterbox, or the Cornell crop centred on the object found above
    /// the table in `depth`, else on the image: `InputTransform::for_frame`), outputs mapped back to
    /// the image's pixels. `depth` is required when the input mode uses it, and must have
    /// the image's size.
    pub fn predict(
        &self,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<(Scene, Timings), InferError> {
        let cfg = self.net.config();
        let t0 = Instant::now();
        let transform = InputTransform::for_frame(rgb, depth, cfg);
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

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_model::InputMode;

    #[test]
    fn ort_without_the_feature_or_library_is_a_clear_error() {
        let dev = Device::flex();
        let net = MultiTaskNet::new(&ModelConfig::tiny_cornell(64, InputMode::Rgd), &dev).unwrap();
        let p = Predictor::new(&net, dev, PostprocessConfig::default());
        assert_eq!(p.backend(), "burn");
        if cfg!(feature = "ort") {
            return; // tests/ort_backend.rs runs it for real
        }
        let e = p
            .with_backend(Backend::Ort { threads: None })
            .err()
            .expect("no ort feature in this build");
        assert!(e.to_string().contains("--features ort"), "{e}");
        assert_eq!("ort".parse::<Backend>(), Ok(Backend::Ort { threads: None }));
        assert!(
            "tensorrt"
                .parse::<Backend>()
                .unwrap_err()
                .contains("burn or ort")
        );
    }
}
