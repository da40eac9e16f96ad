//! Where a network's weights are: the checkpoint layout of a training run, and what
//! `--weights` may name.
//!
//! A training run (`mtgrasp train`) writes `OUT/checkpoints/{best,last}/model.safetensors`;
//! a checkpoint folder holds [`MODEL_FILE`]; a weights file is any `.safetensors` file
//! written by `mtgrasp-model` (configuration in its metadata).

use crate::InferError;
use std::path::{Path, PathBuf};

/// The network's weights file in a checkpoint folder.
pub const MODEL_FILE: &str = "model.safetensors";

/// The folder of checkpoint `name` (`last` or `best`) of the run in `out`:
/// `out/checkpoints/name`.
pub fn checkpoint_dir(out: &Path, name: &str) -> PathBuf {
    out.join("checkpoints").join(name)
}

/// The weights file meant by `--weights`: a `.safetensors` file, a checkpoint folder
/// holding [`MODEL_FILE`], or a run folder (its `checkpoints/best`, else
/// `checkpoints/last`).
pub fn resolve_weights(path: &Path) -> Result<PathBuf, InferError> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.exists() {
        return Err(InferError::file(
            path,
            "weights not found (no such file or folder)",
        ));
    }
    if !path.is_dir() {
        // a device, a pipe or a socket (`/dev/zero`): neither a file nor a folder
        return Err(InferError::file(
            path,
            "not a weights file or folder (a device, pipe or socket): give a .safetensors \
             file, a checkpoint folder or a training run folder",
        ));
    }
    let candidates = [
        path.join(MODEL_FILE),
        checkpoint_dir(path, "best").join(MODEL_FILE),
        checkpoint_dir(path, "last").join(MODEL_FILE),
    ];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        InferError::file(
            path,
            format!(
                "no weights in this folder (looked for {MODEL_FILE}, checkpoints/best/{MODEL_FILE}, checkpoints/last/{MODEL_FILE})"
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_folder_prefers_best_then_last() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let e = resolve_weights(run).unwrap_err().to_string();
        assert!(e.contains("checkpoints/best/model.safetensors"), "{e}");
        let last = checkpoint_dir(run, "last");
        std::fs::create_dir_all(&last).unwrap();
        std::fs::write(last.join(MODEL_FILE), b"x").unwrap();
        assert_eq!(resolve_weights(run).unwrap(), last.join(MODEL_FILE));
        let best = checkpoint_dir(run, "best");
        std::fs::create_dir_all(&best).unwrap();
        std::fs::write(best.join(MODEL_FILE), b"x").unwrap();
        assert_eq!(resolve_weights(run).unwrap(), best.join(MODEL_FILE));
        assert_eq!(resolve_weights(&best).unwrap(), best.join(MODEL_FILE));
        assert_eq!(
            resolve_weights(&best.join(MODEL_FILE)).unwrap(),
            best.join(MODEL_FILE)
        );
        let e = resolve_weights(&run.join("nope")).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("not found"), "{e}");
        #[cfg(unix)]
        {
            let e = resolve_weights(Path::new("/dev/zero"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("not a weights file or folder"), "{e}");
            assert!(!e.contains("in this folder"), "{e}");
        }
    }
}
