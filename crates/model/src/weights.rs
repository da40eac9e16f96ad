//! Saving and loading the network as a safetensors file that carries its configuration.
//!
//! The file is standard safetensors (burn-store's writer; tensor names are the module paths,
//! e.g. `backbone.Darknet53.stages.0.down.conv.weight`, batch-norm running statistics
//! included). Its metadata holds the [`ModelConfig`] as JSON under [`CONFIG_KEY`], so a
//! file alone is enough to rebuild the network ([`MultiTaskNet::load`]); extra metadata
//! (epoch, data set, ...) can be added by the caller. Files are written atomically
//! (temporary file in the same folder, then rename).
//!
//! Loading checks, before touching any weight, that the configuration and every tensor's
//! name, shape and type match the network, and reports the first differences by name.

use crate::ModelError;
use crate::config::ModelConfig;
use crate::net::MultiTaskNet;
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use safetensors::{Dtype, SafeTensors};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Metadata key of the JSON model configuration.
pub const CONFIG_KEY: &str = "mtgrasp.model_config";
/// Metadata key of the format marker, value [`FORMAT_VERSION`].
pub const FORMAT_KEY: &str = "mtgrasp.format";
/// The weights file format written by this version.
pub const FORMAT_VERSION: &str = "mtgrasp-weights-1";

/// The metadata and header of a weights file, read without loading the tensors.
#[derive(Debug, Clone)]
pub struct WeightsInfo {
    /// The model configuration stored in the file.
    pub config: ModelConfig,
    /// Every metadata entry (the configuration included).
    pub metadata: HashMap<String, String>,
    /// Tensor names and shapes.
    pub tensors: BTreeMap<String, Vec<usize>>,
}

/// Largest weights file read, bytes (the paper-size VMRD network is about 250 MB in f32).
pub const MAX_WEIGHTS_BYTES: u64 = 4 << 30;

fn read_file(path: &Path) -> Result<Vec<u8>, ModelError> {
    mtgrasp_data::bounded::read_limited(path, MAX_WEIGHTS_BYTES)
        .map_err(|e| ModelError::weights(path, format!("cannot read weights: {}", e.message)))
}

/// The same safetensors file with its JSON header's keys in sorted order (the metadata is
/// a hash map in burn and in `safetensors`, so its order changes from run to run): the
/// same network always gives the same bytes. The header keeps its length (padding with
/// spaces, as the format allows), so the tensor data is untouched; should the sorted
/// header not fit (it cannot: the same keys and values), the bytes are returned as they
/// were.
fn canonical_header(bytes: Vec<u8>) -> Vec<u8> {
    fn sorted(v: serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Object(m) => {
                let map: BTreeMap<String, serde_json::Value> =
                    m.into_iter().map(|(k, v)| (k, sorted(v))).collect();
                serde_json::Value::Object(map.into_iter().collect())
            }
            other => other,
        }
    }
    let Some(len) = bytes
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(|b| u64::from_le_bytes(b) as usize)
    else {
        return bytes;
    };
    let Some(header) = bytes.get(8..8 + len) else {
        return bytes;
    };
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(header) else {
        return bytes;
    };
    // serde_json's map keeps insertion order only with its `preserve_order` feature;
    // writing the keys from a BTreeMap sorts them either way.
    let Ok(mut text) = serde_json::to_vec(&sorted(value)) else {
        return bytes;
    };
    if text.len() > len {
        return bytes;
    }
    text.resize(len, b' ');
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&bytes[..8]);
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + len..]);
    out
}

fn parse_info(
    path: &Path,
    bytes: &[u8],
) -> Result<(WeightsInfo, HashMap<String, Dtype>), ModelError> {
    let (_, meta) = SafeTensors::read_metadata(bytes)
        .map_err(|e| ModelError::weights(path, format!("not a safetensors weights file: {e}")))?;
    let metadata = meta.metadata().clone().unwrap_or_default();
    let json = metadata.get(CONFIG_KEY).ok_or_else(|| {
        ModelError::weights(
            path,
            format!("no model configuration in the metadata (key {CONFIG_KEY:?}); not an mtgrasp weights file"),
        )
    })?;
    let config: ModelConfig = serde_json::from_str(json).map_err(|e| {
        ModelError::weights(path, format!("model configuration in the metadata: {e}"))
    })?;
    config
        .validate()
        .map_err(|e| ModelError::weights(path, format!("stored configuration: {e}")))?;
    let mut tensors = BTreeMap::new();
    let mut dtypes = HashMap::new();
    for (name, info) in meta.tensors() {
        tensors.insert(name.clone(), info.shape.clone());
        dtypes.insert(name, info.dtype);
    }
    Ok((
        WeightsInfo {
            config,
            metadata,
            tensors,
        },
        dtypes,
    ))
}

/// Reads a weights file's configuration, metadata and tensor list.
pub fn read_weights_info(path: &Path) -> Result<WeightsInfo, ModelError> {
    let bytes = read_file(path)?;
    parse_weights_info(&bytes, path)
}

/// Parses the header of a weights file already in memory: the safetensors header, the
/// metadata, the model configuration (validated, within [`crate::config::limits`]) and
/// the tensor list. `path` names the source in errors.
pub fn parse_weights_info(bytes: &[u8], path: &Path) -> Result<WeightsInfo, ModelError> {
    Ok(parse_info(path, bytes)?.0)
}

/// The leaf fields where two configurations differ, as `field: file has X, expected Y`.
pub fn config_differences(found: &ModelConfig, expected: &ModelConfig) -> Vec<String> {
    fn walk(prefix: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        use serde_json::Value;
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    let null = Value::Null;
                    walk(
                        &p,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push(format!("{prefix}: file has {a}, expected {b}")),
            _ => {}
        }
    }
    let (Ok(a), Ok(b)) = (serde_json::to_value(found), serde_json::to_value(expected)) else {
        return vec!["configuration cannot be compared".into()];
    };
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    out
}

fn summarise(mut items: Vec<String>) -> String {
    const SHOWN: usize = 5;
    let more = items.len().saturating_sub(SHOWN);
    items.truncate(SHOWN);
    let mut s = items.join("; ");
    if more > 0 {
        s.push_str(&format!("; and {more} more"));
    }
    s
}

impl MultiTaskNet {
    /// The network as safetensors bytes, with its configuration and `extra` metadata.
    pub fn to_safetensors_bytes(&self, extra: &[(&str, &str)]) -> Result<Vec<u8>, ModelError> {
        if self.has_folded_batch_norm() {
            // fold_batch_norm's networks are for inference only
            return Err(ModelError::Outputs(
                "the network has its batch norm folded into its convolutions (inference \
                 only) and is not saved: save the network it was folded from"
                    .into(),
            ));
        }
        // burn's batch norm keeps its newest running statistics in a per-thread slot until
        // the next forward pass or `valid()` folds them in, and a save reads the folded
        // value: fold them now, or the file would miss the last training step's update.
        let _ = self.valid();
        let json = serde_json::to_string(self.config()).map_err(|e| {
            ModelError::Outputs(format!("serialising the model configuration: {e}"))
        })?;
        let mut store = SafetensorsStore::from_bytes(None)
            .metadata(CONFIG_KEY, json)
            .metadata(FORMAT_KEY, FORMAT_VERSION);
        for (k, v) in extra {
            store = store.metadata(*k, *v);
        }
        self.save_into(&mut store)
            .map_err(|e| ModelError::Outputs(format!("collecting the weights: {e}")))?;
        let bytes = store
            .get_bytes()
            .map_err(|e| ModelError::Outputs(format!("collecting the weights: {e}")))?;
        Ok(canonical_header(bytes))
    }

    /// Saves the network to `path` atomically, with its configuration in the metadata.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        self.save_with_metadata(path, &[])
    }

    /// [`MultiTaskNet::save`] with extra metadata entries (keys must not start with
    /// `mtgrasp.`, which is reserved).
    pub fn save_with_metadata(
        &self,
        path: &Path,
        extra: &[(&str, &str)],
    ) -> Result<(), ModelError> {
        if let Some((k, _)) = extra.iter().find(|(k, _)| k.starts_with("mtgrasp.")) {
            return Err(ModelError::weights(
                path,
                format!("metadata key {k:?} is reserved"),
            ));
        }
        let bytes = self
            .to_safetensors_bytes(extra)
            .map_err(|e| ModelError::weights(path, e.to_string()))?;
        mtgrasp_data::atomic::write_atomic_bytes(path, &bytes)
            .map_err(|e| ModelError::weights(path, e.message))
    }

    /// Loads a network from a weights file, building it from the configuration the file
    /// carries.
    pub fn load(path: &Path, device: &Device) -> Result<Self, ModelError> {
        let bytes = read_file(path)?;
        let (info, dtypes) = parse_info(path, &bytes)?;
        Self::apply_file(path, bytes, &info, &dtypes, &info.config, device)
    }

    /// Loads a network that must have exactly the configuration `expected` (resuming a
    /// training run): a file written for another configuration is refused with the fields
    /// that differ.
    pub fn load_expecting(
        path: &Path,
        expected: &ModelConfig,
        device: &Device,
    ) -> Result<Self, ModelError> {
        let bytes = read_file(path)?;
        let (info, dtypes) = parse_info(path, &bytes)?;
        let diff = config_differences(&info.config, expected);
        if !diff.is_empty() {
            return Err(ModelError::weights(
                path,
                format!(
                    "weights were written for another model configuration: {}",
                    summarise(diff)
                ),
            ));
        }
        Self::apply_file(path, bytes, &info, &dtypes, expected, device)
    }

    fn apply_file(
        path: &Path,
        bytes: Vec<u8>,
        info: &WeightsInfo,
        dtypes: &HashMap<String, Dtype>,
        cfg: &ModelConfig,
        device: &Device,
    ) -> Result<Self, ModelError> {
        let mut net =
            Self::new(cfg, device).map_err(|e| ModelError::weights(path, e.to_string()))?;
        // Compare names, shapes and types before applying anything.
        let mut problems = Vec::new();
        let mut expected_names = std::collections::HashSet::new();
        for t in net.collect(None, None, false) {
            let want: Vec<usize> = t.shape.iter().copied().collect();
            expected_names.insert(t.name.clone());
            match info.tensors.get(&t.name) {
                None => problems.push(format!("tensor {} {want:?} is missing", t.name)),
                Some(found) if *found != want => problems.push(format!(
                    "tensor {} has shape {found:?}, the network needs {want:?}",
                    t.name
                )),
                Some(_) => {
                    if let Some(d) = dtypes.get(&t.name)
                        && *d != Dtype::F32
                    {
                        problems.push(format!("tensor {} is {d:?}, expected F32", t.name));
                    }
                }
            }
        }
        for name in info.tensors.keys() {
            if !expected_names.contains(name) {
                problems.push(format!("tensor {name} is not part of the network"));
            }
        }
        if !problems.is_empty() {
            return Err(ModelError::weights(
                path,
                format!("weights do not fit the network: {}", summarise(problems)),
            ));
        }
        let mut store = SafetensorsStore::from_bytes(Some(bytes));
        let result = net
            .load_from(&mut store)
            .map_err(|e| ModelError::weights(path, format!("applying the weights: {e}")))?;
        if !result.errors.is_empty() {
            let errs = result.errors.iter().map(|e| e.to_string()).collect();
            return Err(ModelError::weights(
                path,
                format!("applying the weights: {}", summarise(errs)),
            ));
        }
        Ok(net)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::InputMode;
    use burn::tensor::Distribution;

    fn cfg() -> ModelConfig {
        ModelConfig::tiny_cornell(64, InputMode::Rgd)
    }

    /// A fresh network of [`cfg`] saved as `net.safetensors` in a new temporary folder.
    fn saved_fresh_net(dev: &Device) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("net.safetensors");
        MultiTaskNet::new(&cfg(), dev).unwrap().save(&path).unwrap();
        (dir, path)
    }

    fn outputs(net: &MultiTaskNet, x: &Tensor<4>) -> Vec<Vec<f32>> {
        let out = net.forward(x.clone()).unwrap();
        out.od
            .iter()
            .chain(&out.gd)
            .map(|t| t.clone().try_into_vec_as::<f32>().unwrap())
            .collect()
    }

    #[test]
    fn save_load_gives_identical_outputs() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("net.safetensors");
        let dev = Device::flex();
        let ad = dev.clone().autodiff();
        let trained = MultiTaskNet::new(&cfg(), &ad).unwrap();
        // a training-mode forward moves the batch-norm running statistics off their
        // initial values, so the round trip must carry them
        let xa = Tensor::<4>::random([2, 3, 64, 64], Distribution::Normal(0.5, 0.3), &ad);
        trained.forward(xa).unwrap();
        let net = trained.valid();
        net.save_with_metadata(&path, &[("epoch", "3")]).unwrap();
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "no temporary file is left behind");
        let x = Tensor::<4>::random([1, 3, 64, 64], Distribution::Normal(0.5, 0.3), &dev);
        let fresh = MultiTaskNet::new(&cfg(), &dev).unwrap();
        assert_ne!(outputs(&fresh, &x), outputs(&net, &x));
        let loaded = MultiTaskNet::load(&path, &dev).unwrap();
        assert_eq!(loaded.config(), &cfg());
        assert_eq!(outputs(&loaded, &x), outputs(&net, &x));
        let expecting = MultiTaskNet::load_expecting(&path, &cfg(), &dev).unwrap();
        assert_eq!(outputs(&expecting, &x), outputs(&net, &x));
        let info = read_weights_info(&path).unwrap();
        assert_eq!(info.config, cfg());
        assert_eq!(info.metadata.get("epoch").map(String::as_str), Some("3"));
        assert_eq!(
            info.metadata.get(FORMAT_KEY).map(String::as_str),
            Some(FORMAT_VERSION)
        );
        assert!(info.tensors.keys().any(|k| k.contains("running_var")));
    }

    #[test]
    fn loaded_weights_train_on_an_autodiff_device() {
        use burn::optim::{GradientsParams, SgdConfig};
        let dev = Device::flex();
        let (_dir, path) = saved_fresh_net(&dev);
        let ad = dev.clone().autodiff();
        let net = MultiTaskNet::load_expecting(&path, &cfg(), &ad).unwrap();
        let x = Tensor::<4>::random([2, 3, 64, 64], Distribution::Normal(0.5, 0.3), &ad);
        let labels = crate::Labels {
            objects: vec![],
            grasps: vec![crate::GraspLabel {
                rect: mtgrasp_geometry::GraspRect::new(30.0, 30.0, 20.0, 8.0, 0.3),
                class: None,
            }],
        };
        let targets = crate::build_targets(&[labels.clone(), labels], &cfg(), &ad).unwrap();
        let out = net.forward(x).unwrap();
        let terms = crate::loss(&out, &targets, &crate::LossConfig::default()).unwrap();
        let grads = GradientsParams::from_grads(terms.total.backward(), &net);
        // every trainable tensor (convolution weights and biases, batch-norm gamma and beta)
        // receives a gradient; running statistics are buffers
        let trainable = net
            .collect(None, None, false)
            .iter()
            .filter(|t| !t.name.contains("running_"))
            .count();
        assert_eq!(grads.len(), trainable);
        let before = net.clone().valid();
        let after = SgdConfig::new().init().step(0.1, net, grads).valid();
        let probe = Tensor::<4>::ones([1, 3, 64, 64], &dev);
        assert_ne!(outputs(&before, &probe), outputs(&after, &probe));
    }

    #[test]
    fn another_configuration_is_refused_by_field() {
        let dev = Device::flex();
        let (_dir, path) = saved_fresh_net(&dev);
        let mut other = cfg();
        other.backbone.width_multiplier = 0.25;
        other.input.mode = InputMode::Rgbd;
        let e = MultiTaskNet::load_expecting(&path, &other, &dev)
            .unwrap_err()
            .to_string();
        assert!(e.contains("net.safetensors"), "{e}");
        assert!(
            e.contains("backbone.width_multiplier: file has 0.125, expected 0.25"),
            "{e}"
        );
        assert!(e.contains("input.mode"), "{e}");
    }

    #[test]
    fn mismatched_tensors_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("net.safetensors");
        let dev = Device::flex();
        // weights of a wider network under this network's configuration
        let mut wide_cfg = cfg();
        wide_cfg.backbone.width_multiplier = 0.25;
        let mut wide = MultiTaskNet::new(&wide_cfg, &dev).unwrap();
        wide.config = cfg();
        wide.save(&path).unwrap();
        let e = MultiTaskNet::load(&path, &dev).unwrap_err().to_string();
        assert!(
            e.contains("backbone.Darknet19.stages.1.convs.0.conv.weight has shape [16, 8, 3, 3], the network needs [8, 8, 3, 3]"),
            "{e}"
        );
        assert!(e.contains("more"), "{e}");
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let dev = Device::flex();
        let missing = dir.path().join("missing.safetensors");
        let e = MultiTaskNet::load(&missing, &dev).unwrap_err().to_string();
        assert!(
            e.contains("missing.safetensors") && e.contains("cannot read weights"),
            "{e}"
        );
        let junk = dir.path().join("junk.safetensors");
        std::fs::write(&junk, b"definitely not tensors").unwrap();
        let e = MultiTaskNet::load(&junk, &dev).unwrap_err().to_string();
        assert!(e.contains("not a safetensors"), "{e}");
        // a valid safetensors file that mtgrasp did not write
        let foreign = dir.path().join("foreign.safetensors");
        let data = [0u8; 8];
        let view = safetensors::tensor::TensorView::new(Dtype::F32, vec![2], &data).unwrap();
        safetensors::serialize_to_file([("w", view)], None, &foreign).unwrap();
        let e = MultiTaskNet::load(&foreign, &dev).unwrap_err().to_string();
        assert!(e.contains("no model configuration"), "{e}");
        let net = MultiTaskNet::new(&cfg(), &dev).unwrap();
        let e = net
            .save_with_metadata(&dir.path().join("x"), &[("mtgrasp.model_config", "{}")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("reserved"), "{e}");
    }
}
