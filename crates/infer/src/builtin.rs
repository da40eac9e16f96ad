//! The built-in models: the trained networks in the repository's `models/` folder, used
//! when `--weights` is left out.
//!
//! - [`BuiltinModel::Cornell`] (`models/cornell`): the grasp-detection network for one
//!   object on a table, RG-D input (Cornell layout: colour image plus depth).
//! - [`BuiltinModel::VmrdSim`] (`models/vmrd-sim`): the multi-task network (objects,
//!   relations, grasps) trained on simulated piles, colour input.
//!
//! [`BuiltinModel::for_input`] chooses by the input, as `mtgrasp predict` does: the Cornell
//! model when a depth image comes with the colour image, otherwise the VMRD one.
//!
//! The weights are files, not bytes compiled into the binary, so that retraining a model
//! (`models/train.sh NAME`) needs no rebuild and the binary stays small. They are looked
//! for, in this order, in `$MTGRASP_MODELS/NAME/`, in `models/NAME/` next to the
//! executable, in the workspace the executable was built in (`target/{release,debug}/` sits
//! two levels below it), and in the workspace this crate was compiled from; a robot
//! computer gets the binary and the `models/` folder beside it.

use crate::InferError;
use crate::weights::MODEL_FILE;
use std::path::{Path, PathBuf};

/// The variable naming a folder of built-in models (holding `cornell/`, `vmrd-sim/`).
pub const MODELS_VAR: &str = "MTGRASP_MODELS";

/// One of the models shipped in `models/`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuiltinModel {
    /// `models/cornell`: grasps of a single object, RG-D input.
    Cornell,
    /// `models/vmrd-sim`: objects, relations and grasps in a pile, colour input.
    VmrdSim,
}

impl BuiltinModel {
    /// Every built-in model.
    pub const ALL: [BuiltinModel; 2] = [BuiltinModel::Cornell, BuiltinModel::VmrdSim];

    /// The model's folder name under `models/`.
    pub fn name(self) -> &'static str {
        match self {
            BuiltinModel::Cornell => "cornell",
            BuiltinModel::VmrdSim => "vmrd-sim",
        }
    }

    /// The model for an input: the Cornell one when a depth image comes with the colour
    /// image (a single object on a table, as Cornell is recorded), else the VMRD one.
    pub fn for_input(has_depth: bool) -> Self {
        if has_depth {
            BuiltinModel::Cornell
        } else {
            BuiltinModel::VmrdSim
        }
    }

    /// The folders searched for `models/`, in order (see the module's documentation).
    pub fn search_roots() -> Vec<PathBuf> {
        let mut roots = Vec::new();
        if let Some(v) = std::env::var_os(MODELS_VAR).filter(|v| !v.is_empty()) {
            roots.push(PathBuf::from(v));
        }
        if let Some(exe_dir) = std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf))
        {
            roots.push(exe_dir.join("models"));
            // target/release/mtgrasp or target/debug/deps/...: the workspace above target/
            for dir in exe_dir.ancestors().skip(1).take(3) {
                if dir.join("Cargo.toml").is_file() {
                    roots.push(dir.join("models"));
                    break;
                }
            }
        }
        roots.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models"));
        roots.dedup();
        roots
    }

    /// The model's weights file: the first `ROOT/NAME/model.safetensors` of
    /// [`BuiltinModel::search_roots`]; an error lists where it looked.
    pub fn weights(self) -> Result<PathBuf, InferError> {
        let roots = Self::search_roots();
        let candidates: Vec<PathBuf> = roots
            .iter()
            .map(|r| r.join(self.name()).join(MODEL_FILE))
            .collect();
        if let Some(found) = candidates.iter().find(|p| p.is_file()) {
            return Ok(found.clone());
        }
        let looked: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
        Err(InferError::Invalid(format!(
            "the built-in model {} was not found (looked in {}): pass --weights, set \
             {MODELS_VAR} to the repository's models/ folder, or train it with \
             `models/train.sh {}`",
            self.name(),
            looked.join(", "),
            self.name()
        )))
    }
}

impl std::fmt::Display for BuiltinModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "models/{}", self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_chooses_cornell_and_colour_alone_vmrd() {
        assert_eq!(BuiltinModel::for_input(true), BuiltinModel::Cornell);
        assert_eq!(BuiltinModel::for_input(false), BuiltinModel::VmrdSim);
        assert_eq!(BuiltinModel::VmrdSim.to_string(), "models/vmrd-sim");
    }

    #[test]
    fn the_repository_root_is_searched() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        assert!(BuiltinModel::search_roots().contains(&repo));
    }
}
