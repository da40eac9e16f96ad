//! A bench run's folder, so that no finished trial is lost and a run can be resumed:
//!
//! - [`RUN_FILE`] (`sim-bench.json`), written before the first trial: the run's settings
//!   ([`RunSettings`]); it marks the folder as one run's, and `--resume` refuses other
//!   settings, naming each difference ([`RunSettings::differences`]).
//! - [`TRIALS_FILE`] (`trials.jsonl`): while the run goes, every trial's record is appended
//!   the moment it finishes and synced to disk ([`Journal::append`]), in the order trials
//!   finish; a `kill -9` loses at most the trials still running (and a last line cut short,
//!   which [`Journal::open`] drops). When the run completes the file is rewritten
//!   atomically in table order (variant by variant, trial by trial: [`write_trials`]), the
//!   same bytes as a run that was never interrupted (wall times aside).

use super::{BenchConfig, TrialRecord};
use mtgrasp_data::DataError;
use mtgrasp_sim::SimError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The file holding a run's settings.
pub const RUN_FILE: &str = "sim-bench.json";

/// The file holding one record per finished trial.
pub const TRIALS_FILE: &str = "trials.jsonl";

/// Most bytes of a trials file read back (10,000 trials a cell, 9 cells, 3 variants at a
/// few kB a trial stay far below).
const MAX_TRIALS_BYTES: u64 = 4 << 30;

/// Everything a run's records depend on: what `--resume` must find unchanged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    /// The program that wrote the run (`mtgrasp-sim VERSION`).
    pub generator: String,
    /// The bench configuration.
    pub config: BenchConfig,
    /// The perception variants, in run order.
    pub variants: Vec<String>,
    /// Trial ids recorded with pictures and world states.
    pub record: Vec<String>,
    /// Settings outside the bench that the records depend on (the network file and its
    /// content hash, the device), by name.
    pub other: BTreeMap<String, String>,
}

impl RunSettings {
    /// The settings of a run of this program.
    pub fn new(
        config: BenchConfig,
        variants: Vec<String>,
        record: Vec<String>,
        other: BTreeMap<String, String>,
    ) -> Self {
        Self {
            // The name runs were stamped with when the bench lived in mtgrasp-sim, kept so that
            // earlier runs still resume.
            generator: concat!("mtgrasp-sim ", env!("CARGO_PKG_VERSION")).to_string(),
            config,
            variants,
            record,
            other,
        }
    }

    /// Each way `now` differs from these (stored) settings, as `what was (now what)`.
    pub fn differences(&self, now: &RunSettings) -> Vec<String> {
        let mut out = Vec::new();
        let mut differ = |what: &str, was: String, is: String| {
            if was != is {
                out.push(format!("{what} {was} (now {is})"));
            }
        };
        let (a, b) = (&self.config, &now.config);
        let tasks = |c: &BenchConfig| {
            let t: Vec<&str> = c.tasks.iter().map(|t| t.name()).collect();
            t.join(",")
        };
        differ("tasks", tasks(a), tasks(b));
        let objects = |c: &BenchConfig| format!("{}-{}", c.objects.0, c.objects.1);
        differ("objects", objects(a), objects(b));
        differ("trials", a.trials.to_string(), b.trials.to_string());
        differ("seed", a.seed.to_string(), b.seed.to_string());
        differ(
            "max moves",
            a.max_moves.to_string(),
            b.max_moves.to_string(),
        );
        differ(
            "failures in a row",
            a.max_failures_in_a_row.to_string(),
            b.max_failures_in_a_row.to_string(),
        );
        differ(
            "min score",
            a.min_score.to_string(),
            b.min_score.to_string(),
        );
        differ(
            "grasp min score",
            format!("{:?}", a.grasp_min_score),
            format!("{:?}", b.grasp_min_score),
        );
        differ(
            "max opening",
            a.gripper().max_opening.to_string(),
            b.gripper().max_opening.to_string(),
        );
        let size = |c: &BenchConfig| {
            let i = &c.pile.camera.intrinsics;
            format!("{}x{}", i.width, i.height)
        };
        differ("size", size(a), size(b));
        differ(
            "classes",
            format!("{:?}", a.pile.classes),
            format!("{:?}", b.pile.classes),
        );
        differ(
            "target classes",
            format!("{:?}", a.target_classes),
            format!("{:?}", b.target_classes),
        );
        differ(
            "perceptions",
            self.variants.join(","),
            now.variants.join(","),
        );
        differ(
            "recorded trials",
            self.record.join(","),
            now.record.join(","),
        );
        let keys: std::collections::BTreeSet<&String> =
            self.other.keys().chain(now.other.keys()).collect();
        for k in keys {
            let get = |m: &BTreeMap<String, String>| m.get(k).cloned().unwrap_or("none".into());
            differ(k, get(&self.other), get(&now.other));
        }
        differ("program", self.generator.clone(), now.generator.clone());
        if out.is_empty() && self != now {
            out.push("other bench settings".into());
        }
        out
    }
}

/// Writes the run file of `dir` (atomically), creating the folder.
pub fn write_run_file(dir: &Path, settings: &RunSettings) -> Result<(), SimError> {
    let json = serde_json::to_vec_pretty(settings).map_err(|e| SimError::Encode {
        what: RUN_FILE.into(),
        message: e.to_string(),
    })?;
    mtgrasp_data::atomic::write_atomic_bytes(&dir.join(RUN_FILE), &json)?;
    Ok(())
}

/// Reads the run file of `dir`.
pub fn read_run_file(dir: &Path) -> Result<RunSettings, SimError> {
    let path = dir.join(RUN_FILE);
    let bytes = mtgrasp_data::bounded::read_limited(&path, mtgrasp_data::bounded::MAX_TEXT_BYTES)?;
    serde_json::from_slice(&bytes).map_err(|e| SimError::StoredFile {
        path,
        message: format!("not the settings of a sim-bench run of this version ({e})"),
    })
}

/// One finished trial as stored: the line as written (without its newline) and its
/// record.
#[derive(Debug, Clone)]
pub struct StoredTrial {
    /// The JSON line.
    pub line: String,
    /// The record it holds.
    pub record: TrialRecord,
}

/// The trials file of a running bench, appended to from the worker threads.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: Mutex<std::fs::File>,
}

impl Journal {
    /// Opens the trials file of `dir` for appending. `keep`: the trials already in it are
    /// read back and returned (a last line cut short by a kill is dropped and cut off the
    /// file); otherwise the file starts empty.
    pub fn open(dir: &Path, keep: bool) -> Result<(Self, Vec<StoredTrial>), SimError> {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let path = dir.join(TRIALS_FILE);
        let io = |e: std::io::Error| SimError::Data(DataError::io(&path, e));
        let mut stored = Vec::new();
        let file = if keep && path.is_file() {
            let bytes = mtgrasp_data::bounded::read_limited(&path, MAX_TRIALS_BYTES)?;
            let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            let text =
                std::str::from_utf8(&bytes[..complete]).map_err(|e| SimError::StoredFile {
                    path: path.clone(),
                    message: format!("not a trials file: {e}"),
                })?;
            for (n, line) in text.lines().enumerate() {
                let record: TrialRecord =
                    serde_json::from_str(line).map_err(|e| SimError::StoredFile {
                        path: path.clone(),
                        message: format!("line {}: not a trial record ({e})", n + 1),
                    })?;
                stored.push(StoredTrial {
                    line: line.to_string(),
                    record,
                });
            }
            let file = std::fs::OpenOptions::new()
                .append(true)
                .open(&path)
                .map_err(io)?;
            if complete < bytes.len() {
                file.set_len(complete as u64).map_err(io)?;
                file.sync_all().map_err(io)?;
            }
            file
        } else {
            let file = std::fs::File::create(&path).map_err(io)?;
            file.sync_all().map_err(io)?;
            file
        };
        Ok((
            Self {
                path,
                file: Mutex::new(file),
            },
            stored,
        ))
    }

    /// Appends one finished trial's record and syncs it to disk; returns the line written
    /// (without its newline).
    pub fn append(&self, record: &TrialRecord) -> Result<String, SimError> {
        let line = serde_json::to_string(record).map_err(|e| SimError::Encode {
            what: "a trial record".into(),
            message: e.to_string(),
        })?;
        let io = |e: std::io::Error| SimError::Data(DataError::io(&self.path, e));
        let mut file = self
            .file
            .lock()
            .map_err(|_| SimError::invalid("the trials file's lock is poisoned"))?;
        let mut bytes = Vec::with_capacity(line.len() + 1);
        bytes.extend_from_slice(line.as_bytes());
        bytes.push(b'\n');
        file.write_all(&bytes).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok(line)
    }
}

/// Rewrites the trials file of `dir` atomically with `lines` (JSON lines without their
/// newlines), in the order given.
pub fn write_trials<'a>(
    dir: &Path,
    lines: impl IntoIterator<Item = &'a str>,
) -> Result<(), SimError> {
    mtgrasp_data::atomic::write_atomic(&dir.join(TRIALS_FILE), |w| {
        for line in lines {
            w.write_all(line.as_bytes())?;
            w.write_all(b"\n")?;
        }
        Ok(())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Task;

    fn record(id: &str, success: bool) -> TrialRecord {
        TrialRecord {
            id: id.into(),
            variant: "oracle".into(),
            seed: 1,
            task: Task::Cs,
            objects: 3,
            pile_index: 7,
            target: 0,
            target_class: "cup".into(),
            classes: vec!["cup".into(), "box".into(), "apple".into()],
            steps: Vec::new(),
            moves: 1,
            grasps: 1,
            lifts: u32::from(success),
            success,
            failure: (!success).then(|| "two failed grasps in a row".into()),
            seconds: 0.125,
        }
    }

    #[test]
    fn the_journal_keeps_finished_trials_and_drops_a_line_cut_short() {
        let dir = tempfile::tempdir().unwrap();
        let (j, old) = Journal::open(dir.path(), true).unwrap();
        assert!(old.is_empty());
        let a = j.append(&record("cs-3-000", true)).unwrap();
        j.append(&record("cs-3-001", false)).unwrap();
        drop(j);
        // A kill in the middle of the third line.
        let path = dir.path().join(TRIALS_FILE);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"{\"id\":\"cs-3-0").unwrap();
        drop(f);
        let (j, old) = Journal::open(dir.path(), true).unwrap();
        assert_eq!(old.len(), 2);
        assert_eq!(old[0].line, a);
        assert_eq!(old[1].record, record("cs-3-001", false));
        j.append(&record("cs-3-002", true)).unwrap();
        drop(j);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 3, "{text}");
        assert!(text.ends_with("\n"));
        // Starting over empties it; the final rewrite puts lines in the order given.
        let (_, old) = Journal::open(dir.path(), false).unwrap();
        assert!(old.is_empty());
        assert_eq!(std::fs::read(&path).unwrap(), b"");
        write_trials(dir.path(), ["b", "a"]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "b\na\n");
        // A line that is not a record is an error naming it.
        std::fs::write(&path, "{}\n").unwrap();
        let e = Journal::open(dir.path(), true).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }

    #[test]
    fn settings_round_trip_and_name_their_differences() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = BenchConfig::new(160, 120).unwrap();
        let s = RunSettings::new(cfg.clone(), vec!["oracle".into()], vec![], BTreeMap::new());
        write_run_file(dir.path(), &s).unwrap();
        let back = read_run_file(dir.path()).unwrap();
        assert_eq!(back, s);
        assert!(back.differences(&s).is_empty());
        let mut other = cfg;
        other.trials = 45;
        other.seed = 3;
        let mut extra = BTreeMap::new();
        extra.insert("weights".to_string(), "a.safetensors".to_string());
        let now = RunSettings::new(other, vec!["model".into()], vec![], extra);
        let d = s.differences(&now).join("; ");
        for part in [
            "trials 20 (now 45)",
            "seed 0 (now 3)",
            "perceptions oracle (now model)",
            "weights none (now a.safetensors)",
        ] {
            assert!(d.contains(part), "{d}");
        }
    }
}
