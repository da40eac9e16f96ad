//! The one rule for every output of every command: **an output never replaces an input,
//! nor a file the command did not write itself**; `--force` lifts the second half, never
//! the first. Commands check their outputs here before doing any work, and the error names
//! the output and what it would replace.
//!
//! Paths are compared by what they name on disk (canonical path, so symbolic links, `..`
//! and relative or absolute spellings all meet, and on Unix the same file through a hard
//! link too), for single files and folders alike.
//!
//! - Files in an output folder ([`OutputPlan::folder`]: `predict`, `draw`): a file that
//!   exists may be replaced when the folder's [`MANIFEST`] (`.mtgrasp-outputs`) says the
//!   same command wrote it; [`OutputPlan::claim`] adds the files a run is about to write to
//!   it. Two outputs of one run onto the same file are refused as well (two images with the
//!   same id).
//! - A single output file ([`OutputPlan::file`]: `export`, `data show`): nothing records
//!   who wrote it, so a file that exists is replaced only with `--force`.
//! - A run folder ([`check_run_folder`]: `synth`, `sim-bench`): a folder that is not
//!   empty is written only when it holds the command's run file (with `--resume` to
//!   continue it, or `--force`), or with `--force`.

use crate::DataError;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The file, in an output folder, listing the files each command wrote there: one
/// `command<TAB>name` line each.
pub const MANIFEST: &str = ".mtgrasp-outputs";

/// Largest manifest read (a folder of a million pictures is about 30 MB).
const MAX_MANIFEST_BYTES: u64 = 64 << 20;

/// Something a command reads.
#[derive(Debug, Clone)]
struct Input {
    /// How the command line names it (`--image`, `--depth`, `the weights`).
    label: String,
    /// As given.
    path: PathBuf,
    /// What it names on disk.
    canonical: PathBuf,
}

/// A file a command will write, and what it is made from (for the message when two
/// outputs meet).
#[derive(Debug, Clone)]
struct Output {
    path: PathBuf,
    from: Option<PathBuf>,
    /// The folder whose manifest may list it (`None`: a single file named by the user).
    folder: Option<PathBuf>,
}

/// What one run of a command reads and writes, checked before it starts.
#[derive(Debug, Clone)]
pub struct OutputPlan {
    command: String,
    force: bool,
    inputs: Vec<Input>,
    folders: Vec<(String, PathBuf)>,
    outputs: Vec<Output>,
}

/// The file or folder `path` names, or `None` when nothing is there.
fn canonical(path: &Path) -> Option<PathBuf> {
    path.canonicalize().ok()
}

/// Whether two existing paths are the same file: the same canonical path, or on Unix the
/// same device and inode (a hard link).
fn same_file(a: &Path, canonical_b: &Path) -> bool {
    if canonical(a).as_deref() == Some(canonical_b) {
        return true;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(canonical_b)) {
            return x.is_file() && x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    false
}

/// Reads the manifest of `dir`: command -> names.
fn read_manifest(dir: &Path) -> Result<BTreeMap<String, BTreeSet<String>>, DataError> {
    let path = dir.join(MANIFEST);
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    if !path.is_file() {
        return Ok(out);
    }
    let bytes = crate::bounded::read_limited(&path, MAX_MANIFEST_BYTES)?;
    let text = String::from_utf8_lossy(&bytes);
    for line in text.lines() {
        if let Some((command, name)) = line.split_once('\t') {
            out.entry(command.to_string())
                .or_default()
                .insert(name.to_string());
        }
    }
    Ok(out)
}

impl OutputPlan {
    /// A plan for `mtgrasp <command>`; `force` lets outputs replace files the command did
    /// not write (never inputs).
    pub fn new(command: &str, force: bool) -> Self {
        Self {
            command: command.to_string(),
            force,
            inputs: Vec::new(),
            folders: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// Something the command reads, a file or a folder; `label` names it in messages
    /// (`--image`, `the weights`). A path that does not exist is left out (the command
    /// reports it when it reads it).
    pub fn input(&mut self, label: &str, path: &Path) -> &mut Self {
        if let Some(c) = canonical(path) {
            self.inputs.push(Input {
                label: label.to_string(),
                path: path.to_path_buf(),
                canonical: c,
            });
        }
        self
    }

    /// An output folder (`flag` names it, `--out`) and the files the run writes in it, by
    /// name, each with the input it is made from when there is one.
    pub fn folder<'a>(
        &mut self,
        flag: &str,
        dir: &Path,
        files: impl IntoIterator<Item = (String, Option<&'a Path>)>,
    ) -> &mut Self {
        self.folders.push((flag.to_string(), dir.to_path_buf()));
        for (name, from) in files {
            self.outputs.push(Output {
                path: dir.join(name),
                from: from.map(Path::to_path_buf),
                folder: Some(dir.to_path_buf()),
            });
        }
        self
    }

    /// A single output file the user named (`export --out net.onnx`).
    pub fn file(&mut self, path: &Path) -> &mut Self {
        self.outputs.push(Output {
            path: path.to_path_buf(),
            from: None,
            folder: None,
        });
        self
    }

    /// The first input that `path` (which exists) is, if any.
    fn input_at(&self, path: &Path) -> Option<&Input> {
        self.inputs.iter().find(|i| same_file(path, &i.canonical))
    }

    /// Checks every output: the error names the output and the input or the file it
    /// would replace. Call it before any work.
    pub fn check(&self) -> Result<(), DataError> {
        for (flag, dir) in &self.folders {
            crate::atomic::check_output_folder(dir, flag)?;
            if let Some(c) = canonical(dir)
                && let Some(i) = self.inputs.iter().find(|i| i.canonical == c && c.is_dir())
            {
                return Err(DataError::file(
                    dir,
                    format!(
                        "{flag} is the {} folder ({}); the outputs would be written among the \
                         inputs: choose another folder",
                        i.label,
                        i.path.display()
                    ),
                ));
            }
        }
        // Two outputs onto one file (by name: none of them needs to exist yet).
        let mut seen: BTreeMap<PathBuf, &Output> = BTreeMap::new();
        for o in &self.outputs {
            let key = match (o.path.parent().and_then(canonical), o.path.file_name()) {
                (Some(p), Some(n)) => p.join(n),
                _ => o.path.clone(),
            };
            if let Some(first) = seen.insert(key, o) {
                let from = |o: &Output| {
                    o.from
                        .as_ref()
                        .map_or("another output".to_string(), |p| p.display().to_string())
                };
                return Err(DataError::file(
                    &o.path,
                    format!(
                        "{} and {} would both be written to this file: rename one of them",
                        from(first),
                        from(o)
                    ),
                ));
            }
        }
        let mut manifests: BTreeMap<PathBuf, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
        for o in &self.outputs {
            let Ok(meta) = std::fs::symlink_metadata(&o.path) else {
                continue;
            };
            if meta.is_dir() {
                return Err(DataError::file(
                    &o.path,
                    format!(
                        "is a folder, where `mtgrasp {}` would write a file",
                        self.command
                    ),
                ));
            }
            if let Some(i) = self.input_at(&o.path) {
                let same = if i.path == o.path {
                    String::new()
                } else {
                    format!(" {}", i.path.display())
                };
                return Err(DataError::file(
                    &o.path,
                    format!(
                        "this output would replace the input{same} ({}): choose another output \
                         (--force never replaces an input)",
                        i.label
                    ),
                ));
            }
            if self.force {
                continue;
            }
            let ours = match &o.folder {
                Some(dir) => {
                    let manifest = match manifests.entry(dir.clone()) {
                        std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::btree_map::Entry::Vacant(e) => {
                            e.insert(read_manifest(dir)?)
                        }
                    };
                    let name = o
                        .path
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    manifest
                        .get(&self.command)
                        .is_some_and(|names| names.contains(&name))
                }
                None => false,
            };
            if !ours {
                let whose = match &o.folder {
                    Some(dir) => format!(
                        "not written by `mtgrasp {}` ({} does not list it)",
                        self.command,
                        dir.join(MANIFEST).display()
                    ),
                    None => "a file that exists".to_string(),
                };
                return Err(DataError::file(
                    &o.path,
                    format!(
                        "the output would replace {whose}: pass --force to replace it, or \
                         choose another output"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Records, in each output folder's [`MANIFEST`], the files this run is about to write
    /// there (creating the folder), so that a later run of the same command may replace
    /// them. Call it after [`OutputPlan::check`], before writing.
    pub fn claim(&self) -> Result<Claim, DataError> {
        let created = self
            .folders
            .iter()
            .filter(|(_, d)| !d.exists())
            .map(|(_, d)| d.clone())
            .collect();
        self.write_manifests()?;
        Ok(Claim { created })
    }

    fn write_manifests(&self) -> Result<(), DataError> {
        let mut by_folder: BTreeMap<&Path, Vec<String>> = BTreeMap::new();
        for o in &self.outputs {
            if let (Some(dir), Some(name)) = (&o.folder, o.path.file_name()) {
                by_folder
                    .entry(dir)
                    .or_default()
                    .push(name.to_string_lossy().into_owned());
            }
        }
        for (dir, names) in by_folder {
            let mut manifest = read_manifest(dir)?;
            let mine = manifest.entry(self.command.clone()).or_default();
            let before = mine.len();
            mine.extend(names);
            if mine.len() == before && dir.join(MANIFEST).is_file() {
                continue;
            }
            let mut text = String::new();
            for (command, names) in &manifest {
                for n in names {
                    text.push_str(command);
                    text.push('\t');
                    text.push_str(n);
                    text.push('\n');
                }
            }
            crate::atomic::write_atomic_bytes(&dir.join(MANIFEST), text.as_bytes())?;
        }
        Ok(())
    }
}

/// What [`OutputPlan::claim`] did: the output folders it created.
#[derive(Debug, Clone, Default)]
#[must_use = "a run that fails before writing should undo its claim"]
pub struct Claim {
    created: Vec<PathBuf>,
}

impl Claim {
    /// Removes the folders the claim created when nothing but the manifest was written in
    /// them: a run refused by a later check (an unknown target) leaves no trace.
    pub fn undo_unused(&self) {
        for dir in &self.created {
            let only_manifest = std::fs::read_dir(dir).is_ok_and(|entries| {
                entries
                    .flatten()
                    .all(|e| e.file_name().to_str() == Some(MANIFEST))
            });
            if only_manifest {
                let _ = std::fs::remove_file(dir.join(MANIFEST));
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// What [`check_run_folder`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunFolder {
    /// Missing or empty: a new run.
    Empty,
    /// It holds the command's run file (to continue with `--resume`, or to write over
    /// with `--force`).
    HoldsRun,
    /// Not empty and without the run file (written into only with `--force`, or with
    /// `--resume` where the command allows it).
    Other,
}

/// How a command treats a run folder that is not empty.
#[derive(Debug, Clone, Copy)]
pub struct RunFolderRule<'a> {
    /// The command (`synth`, `sim-bench`).
    pub command: &'a str,
    /// The flag naming the folder (`--out`).
    pub flag: &'a str,
    /// The file that marks a folder as one of the command's runs (`synth.json`).
    pub run_file: &'a str,
    /// `--resume` was given.
    pub resume: bool,
    /// `--force` was given.
    pub force: bool,
    /// Whether `--resume` may continue a folder without the run file (`synth` writes it
    /// only when a run completes).
    pub resume_without_run_file: bool,
}

/// The rule for a folder one run owns (`synth`, `sim-bench`): a folder that is not empty
/// is written into only when it holds this command's run file and `--resume` continues
/// it, or with `--force`. Refuses before any work, naming the folder and what it holds.
pub fn check_run_folder(dir: &Path, rule: &RunFolderRule<'_>) -> Result<RunFolder, DataError> {
    crate::atomic::check_output_folder(dir, rule.flag)?;
    if !dir.is_dir() {
        return Ok(RunFolder::Empty);
    }
    let occupied = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .next()
        .is_some();
    if !occupied {
        return Ok(RunFolder::Empty);
    }
    let holds_run = dir.join(rule.run_file).is_file();
    let state = if holds_run {
        RunFolder::HoldsRun
    } else {
        RunFolder::Other
    };
    if rule.force || (rule.resume && (holds_run || rule.resume_without_run_file)) {
        return Ok(state);
    }
    let command = rule.command;
    let message = if holds_run {
        format!(
            "{} is not empty: it holds an earlier `mtgrasp {command}` run ({}): pass --resume \
             to finish or extend it, --force to write over it, or choose another folder",
            rule.flag, rule.run_file
        )
    } else if rule.resume {
        format!(
            "{} holds no `mtgrasp {command}` run to resume (no {}): choose the folder of the \
             run, or --force to write into this one",
            rule.flag, rule.run_file
        )
    } else {
        format!(
            "{} is not empty and holds no `mtgrasp {command}` run ({}): choose an empty or new \
             folder, or pass --force to write into it",
            rule.flag, rule.run_file
        )
    };
    Err(DataError::file(dir, message))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan_into(dir: &Path, names: &[&str], force: bool) -> OutputPlan {
        let mut p = OutputPlan::new("predict", force);
        p.folder(
            "--out",
            dir,
            names.iter().map(|n| (n.to_string(), None::<&Path>)),
        );
        p
    }

    #[test]
    fn an_input_is_never_replaced_by_any_spelling_of_its_path() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("d");
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        let input = dir.join("scene.png");
        std::fs::write(&input, b"input").unwrap();
        // Relative with `..`, through a symbolic link to the folder, and a hard link.
        let spellings = [dir.join("sub/.."), root.path().join("link")];
        #[cfg(unix)]
        std::os::unix::fs::symlink(&dir, root.path().join("link")).unwrap();
        for out in spellings.iter().filter(|p| p.exists()) {
            for force in [false, true] {
                let mut p = plan_into(out, &["scene.png"], force);
                p.input("--image", &input);
                let e = p.check().unwrap_err().to_string();
                assert!(
                    e.contains("would replace the input") && e.contains("--image"),
                    "{e}"
                );
            }
        }
        let other = root.path().join("o");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::hard_link(&input, other.join("scene.png")).unwrap();
        let mut p = plan_into(&other, &["scene.png"], true);
        p.input("--depth", &input);
        assert!(p.check().unwrap_err().to_string().contains("--depth"));
        // A single output file that is the input, by a relative spelling.
        let mut p = OutputPlan::new("export", true);
        p.input("the weights", &input)
            .file(&dir.join("sub/../scene.png"));
        assert!(p.check().unwrap_err().to_string().contains("the weights"));
        assert_eq!(std::fs::read(&input).unwrap(), b"input");
    }

    #[test]
    fn files_the_command_did_not_write_need_force() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        std::fs::write(out.join("a.png"), b"someone's").unwrap();
        let e = plan_into(out, &["a.png", "b.png"], false)
            .check()
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.png") && e.contains("--force"), "{e}");
        plan_into(out, &["a.png"], true).check().unwrap();
        // Claimed files are the command's own from then on; another command's are not.
        let p = plan_into(out, &["b.png", "c.png"], false);
        p.check().unwrap();
        let _ = p.claim().unwrap();
        std::fs::write(out.join("b.png"), b"written").unwrap();
        plan_into(out, &["b.png", "c.png"], false).check().unwrap();
        let mut draw = OutputPlan::new("draw", false);
        draw.folder("--out", out, [("b.png".to_string(), None)]);
        assert!(draw.check().is_err());
        // A single output file that exists needs --force.
        let mut p = OutputPlan::new("export", false);
        p.file(&out.join("b.png"));
        assert!(p.check().unwrap_err().to_string().contains("--force"));
        // A folder where a file would go.
        std::fs::create_dir(out.join("d.png")).unwrap();
        let e = plan_into(out, &["d.png"], true).check().unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
    }

    #[test]
    fn an_unused_claim_leaves_no_folder() {
        let dir = tempfile::tempdir().unwrap();
        let new = dir.path().join("new/out");
        let p = plan_into(&new, &["a.png"], false);
        let claim = p.claim().unwrap();
        assert!(new.join(MANIFEST).is_file());
        claim.undo_unused();
        assert!(!new.exists());
        let claim = p.claim().unwrap();
        std::fs::write(new.join("a.png"), b"x").unwrap();
        claim.undo_unused();
        assert!(
            new.join(MANIFEST).is_file(),
            "kept once something was written"
        );
    }

    #[test]
    fn two_outputs_onto_one_file_and_input_folders_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = OutputPlan::new("predict", true);
        p.folder(
            "--out",
            &dir.path().join("new"),
            [
                ("01121.png".to_string(), Some(Path::new("in/01121.jpg"))),
                ("01121.png".to_string(), Some(Path::new("in/01121.png"))),
            ],
        );
        let e = p.check().unwrap_err().to_string();
        assert!(
            e.contains("in/01121.jpg and in/01121.png would both"),
            "{e}"
        );
        let mut p = plan_into(dir.path(), &["x.png"], true);
        p.input("--image", dir.path());
        let e = p.check().unwrap_err().to_string();
        assert!(e.contains("--out is the --image folder"), "{e}");
    }

    #[test]
    fn run_folders_hold_one_run() {
        let dir = tempfile::tempdir().unwrap();
        let rule = RunFolderRule {
            command: "sim-bench",
            flag: "--out",
            run_file: "sim-bench.json",
            resume: false,
            force: false,
            resume_without_run_file: false,
        };
        let run = dir.path().join("run");
        assert_eq!(check_run_folder(&run, &rule).unwrap(), RunFolder::Empty);
        std::fs::create_dir(&run).unwrap();
        assert_eq!(check_run_folder(&run, &rule).unwrap(), RunFolder::Empty);
        std::fs::write(run.join("notes.txt"), b"x").unwrap();
        let e = check_run_folder(&run, &rule).unwrap_err().to_string();
        assert!(e.contains("holds no `mtgrasp sim-bench` run"), "{e}");
        let resume = RunFolderRule {
            resume: true,
            ..rule
        };
        assert!(check_run_folder(&run, &resume).is_err());
        let force = RunFolderRule {
            force: true,
            ..rule
        };
        assert_eq!(check_run_folder(&run, &force).unwrap(), RunFolder::Other);
        std::fs::write(run.join("sim-bench.json"), b"{}").unwrap();
        let e = check_run_folder(&run, &rule).unwrap_err().to_string();
        assert!(
            e.contains("--resume") && e.contains("sim-bench.json"),
            "{e}"
        );
        assert_eq!(
            check_run_folder(&run, &resume).unwrap(),
            RunFolder::HoldsRun
        );
        let file = run.join("notes.txt");
        let e = check_run_folder(&file, &rule).unwrap_err().to_string();
        assert!(e.contains("must be a folder"), "{e}");
    }
}
