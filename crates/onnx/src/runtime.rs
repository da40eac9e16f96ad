//! Running an exported network with ONNX Runtime (cargo feature `ort`).
//!
//! The library is opened at run time (the `ort` crate's `load-dynamic`), from
//! `ORT_DYLIB_PATH` or, failing that, a `libonnxruntime.so*` next to the executable
//! ([`library_path`]). The PyPI wheel carries one: `pip install onnxruntime`, then
//! `export ORT_DYLIB_PATH=$(python3 -c 'import onnxruntime, pathlib;
//! print(next(pathlib.Path(onnxruntime.__file__).parent.glob("capi/libonnxruntime.so*")))')`.
//!
//! ONNX Runtime allows one environment per process: the first [`OrtNetwork`] creates it,
//! later ones share it. Sessions use graph optimisation level 3 (`ORT_ENABLE_LAYOUT`:
//! the conv + activation fusions of level 2 and the NCHWc layout), the level measured in
//! docs/RESULTS.md (Speed).

use crate::OnnxError;
use crate::export::{ExportOptions, INPUT_NAME, export, output_names, to_bytes};
use mtgrasp_model::{ModelConfig, MultiTaskNet};
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// How to get the library, for error messages.
pub const INSTALL_HINT: &str = "install ONNX Runtime with `pip install onnxruntime` and set \
     ORT_DYLIB_PATH to the wheel's library: export ORT_DYLIB_PATH=$(python3 -c 'import \
     onnxruntime, pathlib; print(next(pathlib.Path(onnxruntime.__file__).parent.glob(\
     \"capi/libonnxruntime.so*\")))') (or put libonnxruntime.so next to the mtgrasp executable)";

/// Where the ONNX Runtime library is: `ORT_DYLIB_PATH` when set (it must exist), else a
/// `libonnxruntime.so*` (or `.dylib`, `onnxruntime.dll`) in the executable's folder.
pub fn library_path() -> Result<PathBuf, OnnxError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(OnnxError::Runtime(format!(
                "ORT_DYLIB_PATH={} is not a file; {INSTALL_HINT}",
                p.display()
            )))
        };
    }
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf));
    if let Some(dir) = exe_dir
        && let Ok(entries) = std::fs::read_dir(&dir)
    {
        let mut found: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("libonnxruntime.") || n == "onnxruntime.dll")
            })
            .collect();
        found.sort();
        if let Some(p) = found.into_iter().next() {
            return Ok(p);
        }
    }
    Err(OnnxError::Runtime(format!(
        "ONNX Runtime was not found (ORT_DYLIB_PATH is unset and no libonnxruntime.so is \
         next to the executable); {INSTALL_HINT}"
    )))
}

static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

fn environment() -> Result<&'static ort::environment::Environment, OnnxError> {
    ENVIRONMENT
        .get_or_init(|| {
            let lib = library_path().map_err(|e| e.to_string())?;
            ort::init_from(&lib)
                .map_err(|e| format!("loading {}: {e}; {INSTALL_HINT}", lib.display()))?
                .with_name("mtgrasp")
                .build()
                .map_err(|e| format!("starting ONNX Runtime from {}: {e}", lib.display()))
        })
        .as_ref()
        .map_err(|e| OnnxError::Runtime(e.clone()))
}

/// One head output: shape `[batch, channels, h, w]` and its values, row-major.
pub type Output = ([usize; 4], Vec<f32>);

/// An exported network in an ONNX Runtime session.
pub struct OrtNetwork {
    session: Mutex<Session>,
    config: ModelConfig,
    outputs: Vec<String>,
}

impl std::fmt::Debug for OrtNetwork {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OrtNetwork")
            .field("outputs", &self.outputs)
            .finish_non_exhaustive()
    }
}

fn ort_error(
    what: &str,
) -> impl Fn(ort::Error<ort::session::builder::SessionBuilder>) -> OnnxError + '_ {
    move |e| OnnxError::Runtime(format!("{what}: {e}"))
}

impl OrtNetwork {
    /// Exports `net` in memory and opens it in ONNX Runtime with `threads` intra-op
    /// threads (`None`: ONNX Runtime's default, one per core).
    pub fn new(net: &MultiTaskNet, threads: Option<usize>) -> Result<Self, OnnxError> {
        let bytes = to_bytes(&export(net, &ExportOptions::default())?);
        let env = environment()?;
        let mut builder = Session::builder(env)
            .map_err(|e| OnnxError::Runtime(format!("ONNX Runtime session: {e}")))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(ort_error("ONNX Runtime optimisation level"))?;
        if let Some(n) = threads {
            builder = builder
                .with_intra_threads(n)
                .map_err(ort_error("ONNX Runtime threads"))?;
        }
        let session = builder
            .commit_from_memory(&bytes)
            .map_err(|e| OnnxError::Runtime(format!("ONNX Runtime refused the graph: {e}")))?;
        Ok(Self {
            session: Mutex::new(session),
            config: net.config().clone(),
            outputs: output_names(net.config()),
        })
    }

    /// The configuration of the exported network.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Runs a `[batch, channels, h, w]` input (row-major `x`); the outputs in
    /// [`output_names`] order (OD scales, then GD scales), as `HeadOutputs` holds them.
    pub fn run(&self, x: Vec<f32>, shape: [usize; 4]) -> Result<Vec<Output>, OnnxError> {
        if shape.iter().product::<usize>() != x.len() {
            return Err(OnnxError::Invalid(format!(
                "input of {} values does not have shape {shape:?}",
                x.len()
            )));
        }
        let input = ort::value::Tensor::from_array((shape, x))
            .map_err(|e| OnnxError::Runtime(format!("input tensor: {e}")))?;
        let mut session = self
            .session
            .lock()
            .map_err(|_| OnnxError::Runtime("the ONNX Runtime session was poisoned".into()))?;
        let out = session
            .run(ort::inputs![INPUT_NAME => input])
            .map_err(|e| OnnxError::Runtime(format!("ONNX Runtime run: {e}")))?;
        self.outputs
            .iter()
            .map(|name| {
                let (s, v) = out[name.as_str()]
                    .try_extract_tensor::<f32>()
                    .map_err(|e| OnnxError::Runtime(format!("output {name}: {e}")))?;
                let dims: Vec<usize> = s.iter().map(|&d| d.max(0) as usize).collect();
                let dims: [usize; 4] = dims.try_into().map_err(|d: Vec<usize>| {
                    OnnxError::Runtime(format!("output {name} has shape {d:?}, not 4-D"))
                })?;
                Ok((dims, v.to_vec()))
            })
            .collect()
    }
}
