//! Replacing a checkpoint folder as one unit.
//!
//! A checkpoint is several files (weights, optimiser state, parameter ids, run state) that
//! must belong together. Each file is written atomically (temporary file + rename) into a
//! fresh sibling folder `NAME.tmp-PID`; once all are there the old folder is renamed to
//! `NAME.old`, the new one to `NAME`, and `NAME.old` is deleted. A crash at any moment
//! leaves either the complete old checkpoint (as `NAME`, or as `NAME.old` when the crash
//! fell between the two renames) or the complete new one; [`existing`] finds it.

use crate::TrainError;
use std::path::{Path, PathBuf};

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    dir.with_file_name(format!("{name}{suffix}"))
}

/// Fills a new folder with `fill` and puts it in place of `dir` (see the module doc).
/// On error nothing replaces `dir` and the temporary folder is removed.
pub fn replace_dir(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<(), TrainError>,
) -> Result<(), TrainError> {
    let tmp = sibling(dir, &format!(".tmp-{}", std::process::id()));
    let old = sibling(dir, ".old");
    let at = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| TrainError::file(&p, format!("replacing a checkpoint folder: {e}"))
    };
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(at(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(at(&tmp))?;
    if let Err(e) = fill(&tmp) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let swap = || -> Result<(), TrainError> {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(at(&old))?;
        }
        if dir.exists() {
            std::fs::rename(dir, &old).map_err(at(dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(at(dir))?;
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(at(&old))?;
        }
        Ok(())
    };
    swap().inspect_err(|_| {
        let _ = std::fs::remove_dir_all(&tmp);
    })
}

/// The complete checkpoint folder for `dir`: `dir` itself, or `dir.old` when a crash
/// interrupted [`replace_dir`] between its renames; `None` when neither exists.
pub fn existing(dir: &Path) -> Option<PathBuf> {
    if dir.is_dir() {
        return Some(dir.to_path_buf());
    }
    let old = sibling(dir, ".old");
    old.is_dir().then_some(old)
}

/// Removes what a killed run left in its folder `out` (call it before resuming, when no
/// other process writes the run): temporary checkpoint folders of any process
/// (`checkpoints/NAME.tmp-PID`), `NAME.old` beside a complete `NAME`, and the temporary
/// files of atomic writes (`.FILE.tmpPID`) in `out` and its `checkpoints/*` folders.
/// Returns what was removed.
pub fn tidy(out: &Path) -> Result<Vec<PathBuf>, TrainError> {
    let mut removed = Vec::new();
    let ckpt = out.join("checkpoints");
    let list = |d: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(d)
            .map(|rd| rd.flatten().map(|e| e.path()).collect())
            .unwrap_or_default()
    };
    let name_of = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    let is_atomic_tmp = |n: &str| n.starts_with('.') && n.contains(".tmp");
    let mut folders = vec![out.to_path_buf()];
    for p in list(&ckpt) {
        let Some(n) = name_of(&p) else { continue };
        let stale = n.contains(".tmp-")
            || n.strip_suffix(".old")
                .is_some_and(|base| ckpt.join(base).is_dir());
        if p.is_dir() && stale {
            std::fs::remove_dir_all(&p).map_err(|e| TrainError::file(&p, e.to_string()))?;
            removed.push(p);
        } else if p.is_dir() {
            folders.push(p);
        }
    }
    for d in folders {
        for p in list(&d) {
            if p.is_file() && name_of(&p).is_some_and(|n| is_atomic_tmp(&n)) {
                std::fs::remove_file(&p).map_err(|e| TrainError::file(&p, e.to_string()))?;
                removed.push(p);
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_folder_and_recovers_the_old_one() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("last");
        let write = |d: &Path, name: &str, text: &str| {
            std::fs::write(d.join(name), text).map_err(|e| TrainError::file(d, e.to_string()))
        };
        replace_dir(&dir, |d| write(d, "a", "1")).unwrap();
        replace_dir(&dir, |d| write(d, "b", "2")).unwrap();
        assert!(!dir.join("a").exists());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        // A failing fill leaves the previous checkpoint alone and no temporary folder.
        let r = replace_dir(&dir, |d| {
            write(d, "c", "3")?;
            Err(TrainError::file(d, "disk full"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
        // A crash between the renames: only `last.old` is left, and it is found.
        std::fs::rename(&dir, root.path().join("last.old")).unwrap();
        assert_eq!(existing(&dir), Some(root.path().join("last.old")));
        assert_eq!(existing(&root.path().join("nothing")), None);
    }

    #[test]
    fn tidy_removes_what_killed_runs_left() {
        let out = tempfile::tempdir().unwrap();
        let ckpt = out.path().join("checkpoints");
        for d in ["last", "last.old", "best.tmp-12345", "best.old"] {
            std::fs::create_dir_all(ckpt.join(d)).unwrap();
        }
        std::fs::write(out.path().join("metrics.csv"), "x").unwrap();
        std::fs::write(out.path().join(".metrics.csv.tmp999"), "x").unwrap();
        std::fs::write(ckpt.join("last/.state.json.tmp7"), "x").unwrap();
        std::fs::write(ckpt.join("last/state.json"), "x").unwrap();
        let removed = tidy(out.path()).unwrap();
        assert_eq!(removed.len(), 4, "{removed:?}");
        // `best.old` stays: it is the only complete `best`.
        let mut left: Vec<String> = std::fs::read_dir(&ckpt)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["best.old", "last"]);
        assert!(out.path().join("metrics.csv").is_file());
        assert!(ckpt.join("last/state.json").is_file());
    }
}
