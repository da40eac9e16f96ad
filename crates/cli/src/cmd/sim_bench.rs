//! `mtgrasp sim-bench`: the paper's robot experiments (cluttered, stacking, invisible
//! target) replayed closed-loop in the simulator, for several perception variants side by
//! side (wiring only: trials, robot and the oracle are `mtgrasp_closed_loop`; the network
//! is `mtgrasp_infer`).

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mtgrasp_closed_loop::export::{frame_id, write_export_image_set};
use mtgrasp_closed_loop::{
    BenchConfig, Journal, Observation, Oracle, Perception, RUN_FILE, RunSettings, StoredTrial,
    TRIALS_FILE, Task, TrialRecord, TrialSpec, VariantSummary, read_run_file, run_trials,
    summarise, table_text, trial_specs, write_run_file, write_trials,
};
use mtgrasp_data::DepthImage;
use mtgrasp_data::atomic::write_atomic_bytes;
use mtgrasp_data::image_io::RgbImage;
use mtgrasp_data::outputs::{OutputPlan, RunFolder, RunFolderRule, check_run_folder};
use mtgrasp_infer::{Calibration, Predictor};
use mtgrasp_scene::{PostprocessConfig, Scene};
use mtgrasp_sim::class_indices;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `mtgrasp sim-bench`.
#[derive(Args)]
pub struct SimBenchArgs {
    /// Trained network for the `model` and `no-reasoning` variants (a `.safetensors`
    /// file, a checkpoint folder or a training run's folder). Left out, the built-in pile
    /// model `models/vmrd-sim` (said on stderr).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Perception variants, comma-separated: model, oracle, no-reasoning. Default: all
    /// three (the model being --weights or the built-in pile model, as in predict, serve
    /// and demo).
    #[arg(long, value_delimiter = ',')]
    pub perception: Vec<String>,
    /// Tasks, comma-separated: cs (cluttered, 3-5 objects), ss (stacking, 2-4), is
    /// (invisible target, 3-5).
    #[arg(long, value_delimiter = ',', default_value = "cs,ss,is")]
    pub tasks: Vec<String>,
    /// Object counts, `MIN-MAX` or `N` (intersected with each task's counts).
    #[arg(long, default_value = "2-5", value_parser = parse_range)]
    pub objects: (u32, u32),
    /// Trials per task and object count (1..10000).
    #[arg(long, default_value_t = 20)]
    pub trials: u32,
    /// Run seed: the same seed gives the same table.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder: sim-bench.json (the run's settings), trials.jsonl (each trial's
    /// record as it finishes), table.md, summary.json, trials/ID/ for --record. It must be
    /// new or empty, or hold an interrupted run to continue with --resume.
    #[arg(long, default_value = "sim-bench-out")]
    pub out: PathBuf,
    /// Finish the run in --out: keep the trials it finished, run the others. Refused when
    /// the settings differ from the run's (each difference named).
    #[arg(long)]
    pub resume: bool,
    /// Write into --out even though it holds files: an earlier run is started over.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Print `{"variant": {"cs": {"3": {"trials", "success"}}}}` instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Trial ids to record (every step's picture and world state), e.g. `is-4-000`;
    /// repeatable or comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub record: Vec<String>,
    /// Write every step's frame with its exact labels into DIR as a VMRD-layout data set
    /// (image set `trainval`; ids `TRIAL-VARIANT-STEP`): the piles after one, two, three
    /// removals, to mix into training. DIR must be new or empty; not with --resume.
    #[arg(long, value_name = "DIR", conflicts_with = "resume")]
    pub export_frames: Option<PathBuf>,
    /// Moves (grasp attempts) per trial before it fails (1 to 100).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub max_moves: u32,
    /// Gripper: largest opening, metres (the paper's Baxter: 0.075).
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = 0.075)]
    pub max_opening: f32,
    /// Act on objects and grasps scoring above this. Default: the network's calibrated
    /// gate (`calibration.toml` beside its weights, `mtgrasp calibrate`), else 0.25.
    #[arg(value_parser = crate::cmd::number_f32, long)]
    pub min_score: Option<f32>,
    /// Act on grasps (an object's paired grasp among them) scoring above this. Default:
    /// --min-score when that is given, else the network's calibrated grasp gate, else the
    /// objects' gate.
    #[arg(value_parser = crate::cmd::number_f32, long)]
    pub grasp_min_score: Option<f32>,
    /// Draw objects from these classes, comma-separated VMRD names. Default: the demo's
    /// eight (box, banana, apple, cup, screwdriver, tape, bottle, umbrella) plus the flat
    /// covers notebook and towel.
    #[arg(long, value_name = "NAMES")]
    pub classes: Option<String>,
    /// Classes a target may have, comma-separated VMRD names, or `all` (any object of the
    /// pile). Default: the demo's eight; the flat covers are obstacles, not targets.
    #[arg(long, value_name = "NAMES")]
    pub target_classes: Option<String>,
    /// Image size `WxH` (the demo model was trained on 320x240).
    #[arg(long, default_value = "320x240", value_parser = parse_size)]
    pub size: (u32, u32),
    /// burn backend for the network: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU).
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Worker threads, 1 to 256 (default: one per CPU).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=256))]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_range(s: &str) -> Result<(u32, u32), String> {
    super::parse_count_range(s, Some(20))
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    super::parse_image_size(s, (64, 48), (1920, 1440))
}

/// The size and FNV-1a 64-bit hash of a file's bytes: what `--resume` compares to know
/// that the network is the same.
fn file_digest(path: &Path) -> anyhow::Result<String> {
    let mut f = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut len: u64 = 0;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        len += n as u64;
        for &b in &buf[..n] {
            hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    Ok(format!("{len} bytes, fnv1a64 {hash:016x}"))
}

/// The trained network as a perception; `reasoning: false` drops its relations (the
/// ablation: the target is grasped whenever it is seen, covers are never removed first).
struct ModelPerception<'a> {
    predictor: &'a Mutex<Predictor>,
    reasoning: bool,
}

impl Perception for ModelPerception<'_> {
    fn name(&self) -> &str {
        if self.reasoning {
            "model"
        } else {
            "no-reasoning"
        }
    }

    fn perceive(&self, obs: &Observation<'_>) -> Result<Scene, String> {
        let f = obs.frame;
        let rgb = RgbImage::from_raw(f.width, f.height, f.rgb.clone())
            .ok_or("frame has the wrong size")?;
        let depth = DepthImage::from_vec(f.width, f.height, f.sensor_depth.clone())
            .ok_or("depth has the wrong size")?;
        let p = self.predictor.lock().map_err(|_| "network lock poisoned")?;
        let (mut scene, _) = p.predict(&rgb, Some(&depth)).map_err(|e| e.to_string())?;
        if !self.reasoning {
            scene.relations.clear();
            scene.dropped_relations.clear();
            for o in &mut scene.objects {
                o.children.clear();
                o.parents.clear();
            }
        }
        Ok(scene)
    }
}

/// A sim-bench run as it goes through its stages: the arguments resolved (the bench, the
/// variants, the trials, the network's file), then the output folder, the network, the
/// journal, the trials variant by variant and the table.
struct SimBench<'a> {
    /// The command line.
    a: &'a SimBenchArgs,
    /// The bench the arguments describe.
    cfg: BenchConfig,
    /// The perception variants, each once, in the order first given.
    variants: Vec<String>,
    /// Every trial of the run, in table order.
    specs: Vec<TrialSpec>,
    /// The network's weights (--weights or the built-in pile model), when a variant needs
    /// one.
    weights: Option<PathBuf>,
    /// The weights file `weights` names, resolved once.
    network: Option<PathBuf>,
    /// The thresholds that came with the weights (`calibration.toml`).
    calibration: Option<Calibration>,
}

/// The output folder checked and the run's settings known.
struct Folder {
    /// What the records depend on, as stored in the run file.
    settings: RunSettings,
    /// Whether an interrupted run in --out is finished (--resume on a folder holding one).
    resuming: bool,
    /// The network's weights file, resolved.
    network: Option<PathBuf>,
}

/// The trials finished before (by variant and id) and the journal that takes the new ones.
struct Started {
    /// The trial journal (trials.jsonl) the run appends to.
    journal: Journal,
    /// The trials finished by an earlier, interrupted run, by variant and id.
    done: BTreeMap<(String, String), StoredTrial>,
}

/// Runs the subcommand.
pub fn run(a: SimBenchArgs) -> anyhow::Result<ExitCode> {
    let bench = SimBench::resolve(&a)?;
    let folder = bench.check_folder()?;
    let predictor = bench.load_network(folder.network.as_deref())?;
    let started = bench.start(&folder)?;
    let lines = Mutex::new(BTreeMap::new());
    let mut all: Vec<(String, Vec<TrialRecord>)> = Vec::new();
    for v in &bench.variants {
        let records = bench.run_variant(v, predictor.as_ref(), &started, &lines)?;
        all.push((v.clone(), records));
    }
    bench.write_trials(started, lines)?;
    if let Some(dir) = &a.export_frames {
        let ids: Vec<String> = all
            .iter()
            .flat_map(|(v, records)| {
                records.iter().flat_map(move |r| {
                    (0..r.steps.len() as u32).map(move |k| frame_id(&r.id, v, k))
                })
            })
            .collect();
        let set = write_export_image_set(dir, &ids)?;
        if !a.quiet && !a.json {
            eprintln!("exported {} frames: {}", ids.len(), set.display());
        }
    }
    let (table, json) = bench.write_table(&all)?;
    if a.json {
        println!("{json}");
    } else {
        print!("{table}");
        println!("records: {}", a.out.join("trials.jsonl").display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Refuses a folder that exists and holds anything (or is a file): an export never
/// writes into an existing data set.
fn check_new_folder(dir: &Path, flag: &str) -> anyhow::Result<()> {
    mtgrasp_data::atomic::check_output_folder(dir, flag)?;
    if dir.is_dir() {
        let mut entries =
            std::fs::read_dir(dir).with_context(|| format!("{flag} {}", dir.display()))?;
        if entries.next().is_some() {
            bail!(
                "{flag} {}: the folder holds files; an export goes into a new or empty folder",
                dir.display()
            );
        }
    }
    Ok(())
}

/// The bench the arguments describe (tasks, counts, gripper, classes), validated.
fn bench_config(a: &SimBenchArgs) -> anyhow::Result<BenchConfig> {
    let mut cfg = BenchConfig::new(a.size.0, a.size.1)?;
    let mut tasks = Vec::new();
    for t in &a.tasks {
        tasks.push(t.parse::<Task>().map_err(anyhow::Error::msg)?);
    }
    cfg.tasks = tasks;
    cfg.objects = a.objects;
    cfg.trials = a.trials;
    cfg.seed = a.seed;
    cfg.max_moves = a.max_moves;
    cfg.min_score = a.min_score.unwrap_or(super::DEFAULT_MIN_SCORE);
    cfg.grasp_min_score = a.grasp_min_score;
    // The one gripper of labels and robot.
    cfg.pile.grasps.gripper.max_opening = a.max_opening;
    if let Some(list) = &a.classes {
        let names: Vec<&str> = list
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        cfg.pile.classes = Some(class_indices(&names)?);
    }
    if let Some(list) = &a.target_classes {
        cfg.target_classes = if list.trim() == "all" {
            None
        } else {
            let names: Vec<&str> = list
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .collect();
            class_indices(&names).context("--target-classes")?;
            Some(names.iter().map(|n| n.to_string()).collect())
        };
    }
    cfg.validate()?;
    Ok(cfg)
}

/// The perception variants of --perception (default: all three, the network being
/// --weights or the built-in pile model), each once, in the order first given.
fn perception_variants(a: &SimBenchArgs) -> anyhow::Result<Vec<String>> {
    let mut variants: Vec<String> = if a.perception.is_empty() {
        vec!["model".into(), "oracle".into(), "no-reasoning".into()]
    } else {
        a.perception
            .iter()
            .map(|s| s.trim().to_lowercase())
            .collect()
    };
    // Each variant once, in the order first given.
    let mut seen = std::collections::BTreeSet::new();
    variants.retain(|v| seen.insert(v.clone()));
    for v in &variants {
        if !["model", "oracle", "no-reasoning"].contains(&v.as_str()) {
            bail!("unknown perception {v:?} (model, oracle, no-reasoning)");
        }
    }
    Ok(variants)
}

impl<'a> SimBench<'a> {
    /// Resolves the arguments: the bench, the variants, the trials (--record checked
    /// against them) and, when a variant needs one, the network (--weights, or the
    /// built-in pile model, said on stderr).
    fn resolve(a: &'a SimBenchArgs) -> anyhow::Result<Self> {
        let mut cfg = bench_config(a)?;
        let variants = perception_variants(a)?;
        let needs_model = variants.iter().any(|v| v != "oracle");
        let specs = trial_specs(&cfg);
        for id in &a.record {
            if !specs.iter().any(|s| &s.id == id) {
                bail!("--record {id:?} is not a trial of this run (ids look like cs-3-000)");
            }
        }
        // The network: --weights, or the built-in pile model.
        let weights = if needs_model {
            let (w, note) = crate::cmd::weights_or_builtin_note(
                a.weights.clone(),
                mtgrasp_infer::BuiltinModel::VmrdSim,
                Some("sim-bench's piles are VMRD-like"),
            )?;
            if let Some(note) = note {
                eprintln!("{note}");
            }
            Some(w)
        } else {
            None
        };
        let network = match &weights {
            Some(w) => Some(
                mtgrasp_infer::weights::resolve_weights(w)
                    .with_context(|| format!("--weights {}", w.display()))?,
            ),
            None => None,
        };
        // Its calibrated gate, unless --min-score is given.
        let calibration = match &network {
            Some(file) => Calibration::for_weights(file)?,
            None => None,
        };
        if let (None, Some(c)) = (a.min_score, &calibration) {
            cfg.min_score = c.min_score;
            if a.grasp_min_score.is_none() {
                cfg.grasp_min_score = c.grasp_min_score;
            }
        }
        Ok(Self {
            a,
            cfg,
            variants,
            specs,
            weights,
            network,
            calibration,
        })
    }

    /// Checks the output folder before any work (one run's, `mtgrasp_data::outputs`) and
    /// the run's settings; on --resume, refuses settings that differ from the stored run's.
    fn check_folder(&self) -> anyhow::Result<Folder> {
        let a = self.a;
        let state = check_run_folder(
            &a.out,
            &RunFolderRule {
                command: "sim-bench",
                flag: "--out",
                run_file: RUN_FILE,
                resume: a.resume,
                force: a.force,
                resume_without_run_file: false,
            },
        )?;
        let mut outputs = OutputPlan::new("sim-bench", true);
        if let Some(w) = &self.weights {
            outputs.input("--weights", w);
        }
        let names = [RUN_FILE, TRIALS_FILE, "table.md", "summary.json"];
        outputs.folder("--out", &a.out, names.map(|n| (n.to_string(), None)));
        outputs.check()?;
        if let Some(dir) = &a.export_frames {
            check_new_folder(dir, "--export-frames")?;
        }
        let (network, other) = self.network_identity()?;
        let settings = RunSettings::new(
            self.cfg.clone(),
            self.variants.clone(),
            a.record.clone(),
            other,
        );
        let resuming = a.resume && state == RunFolder::HoldsRun;
        if resuming {
            let stored = read_run_file(&a.out)?;
            let differ = stored.differences(&settings);
            if !differ.is_empty() {
                bail!(
                    "{}: the run in this folder was made with {}; --resume needs the same \
                     settings (or choose another folder)",
                    a.out.join(RUN_FILE).display(),
                    differ.join(", ")
                );
            }
        }
        Ok(Folder {
            settings,
            resuming,
            network,
        })
    }

    /// The network's weights file and what the records depend on besides the bench: the
    /// network's file and content, the device.
    fn network_identity(&self) -> anyhow::Result<(Option<PathBuf>, BTreeMap<String, String>)> {
        let mut other = BTreeMap::new();
        let network = match &self.network {
            Some(file) => {
                let shown = file.canonicalize().unwrap_or_else(|_| file.clone());
                other.insert("weights".to_string(), shown.display().to_string());
                other.insert("weights content".to_string(), file_digest(file)?);
                other.insert(
                    "device".to_string(),
                    self.a.device.trim().to_ascii_lowercase(),
                );
                other.insert(
                    "calibration".to_string(),
                    self.calibration.as_ref().map_or("none".to_string(), |c| {
                        format!(
                            "relation_score_threshold {}, min_score {}, grasp_min_score {:?}",
                            c.relation_score_threshold, c.min_score, c.grasp_min_score
                        )
                    }),
                );
                Some(file.clone())
            }
            None => None,
        };
        Ok((network, other))
    }

    /// Loads the network on --device, when there is one.
    fn load_network(&self, network: Option<&Path>) -> anyhow::Result<Option<Mutex<Predictor>>> {
        let Some(file) = network else {
            return Ok(None);
        };
        let device = mtgrasp_model::device_from_name(&self.a.device)?;
        let (p, file) = Predictor::load(file, device, PostprocessConfig::default())
            .with_context(|| format!("loading --weights {}", file.display()))?;
        if !self.a.quiet {
            eprintln!("network: {}", file.display());
        }
        Ok(Some(Mutex::new(p)))
    }

    /// Starts the run in --out (a new one: the stale table removed, the run file written)
    /// or opens the interrupted one, and reads the trials it finished.
    fn start(&self, folder: &Folder) -> anyhow::Result<Started> {
        let a = self.a;
        if !folder.resuming {
            // A new run (or one started over with --force): no table of another run is left
            // beside its records.
            for stale in ["table.md", "summary.json"] {
                let p = a.out.join(stale);
                if p.is_file() {
                    std::fs::remove_file(&p)
                        .with_context(|| format!("removing {}", p.display()))?;
                }
            }
            write_run_file(&a.out, &folder.settings)?;
        }
        let (journal, stored) = Journal::open(&a.out, folder.resuming)?;
        // The trials finished before, by variant and id.
        let mut done: BTreeMap<(String, String), StoredTrial> = BTreeMap::new();
        for t in stored {
            let key = (t.record.variant.clone(), t.record.id.clone());
            let known = self.variants.contains(&key.0) && self.specs.iter().any(|s| s.id == key.1);
            if !known {
                bail!(
                    "{}: trial {} of perception {} is not part of this run",
                    a.out.join(TRIALS_FILE).display(),
                    key.1,
                    key.0
                );
            }
            done.insert(key, t);
        }
        if folder.resuming && !a.quiet && !a.json {
            eprintln!(
                "resuming {}: {} of {} trials already finished",
                a.out.display(),
                done.len(),
                self.specs.len() * self.variants.len()
            );
        }
        Ok(Started { journal, done })
    }

    /// Runs the trials of variant `v` not finished before, each journalled (its line kept in
    /// `lines`) as it finishes, behind a progress bar; returns all its records, the earlier
    /// ones included, in table order.
    fn run_variant(
        &self,
        v: &str,
        predictor: Option<&Mutex<Predictor>>,
        started: &Started,
        lines: &Mutex<BTreeMap<(String, String), String>>,
    ) -> anyhow::Result<Vec<TrialRecord>> {
        let a = self.a;
        let specs = &self.specs;
        let done = &started.done;
        let oracle = Oracle {
            jaw_size: self.cfg.gripper().jaw_size,
        };
        let model;
        let perception: &dyn Perception = match v {
            "oracle" => &oracle,
            name => {
                model = ModelPerception {
                    predictor: predictor.context("no network")?,
                    reasoning: name == "model",
                };
                &model
            }
        };
        let todo: Vec<TrialSpec> = specs
            .iter()
            .filter(|s| !done.contains_key(&(v.to_string(), s.id.clone())))
            .cloned()
            .collect();
        let bar = if a.quiet || a.json {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(specs.len() as u64)
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>12} [{bar:30}] {pos}/{len} trials, {elapsed}, eta {eta}",
            )?
            .progress_chars("=> "),
        );
        bar.set_prefix(v.to_string());
        bar.set_position((specs.len() - todo.len()) as u64);
        let t0 = Instant::now();
        let out = &a.out;
        let record = |s: &TrialSpec| {
            a.record
                .contains(&s.id)
                .then(|| out.join("trials").join(&s.id).join(v))
        };
        let finished = |r: &TrialRecord| -> Result<(), mtgrasp_sim::SimError> {
            let line = started.journal.append(r)?;
            if let Ok(mut l) = lines.lock() {
                l.insert((r.variant.clone(), r.id.clone()), line);
            }
            bar.inc(1);
            Ok(())
        };
        let new = run_trials(
            &self.cfg,
            &todo,
            perception,
            a.threads,
            &record,
            a.export_frames.as_deref(),
            &finished,
        )?;
        bar.finish_and_clear();
        if !a.quiet && !a.json {
            eprintln!(
                "{v}: {} trials in {:.1} s",
                new.len(),
                t0.elapsed().as_secs_f64()
            );
        }
        let mut new: BTreeMap<String, TrialRecord> =
            new.into_iter().map(|r| (r.id.clone(), r)).collect();
        Ok(specs
            .iter()
            .filter_map(|s| {
                new.remove(&s.id).or_else(|| {
                    done.get(&(v.to_string(), s.id.clone()))
                        .map(|t| t.record.clone())
                })
            })
            .collect())
    }

    /// Writes trials.jsonl anew: the records in table order (variant by variant, trial by
    /// trial), each line as it was journalled: the file an uninterrupted run writes.
    fn write_trials(
        &self,
        started: Started,
        lines: Mutex<BTreeMap<(String, String), String>>,
    ) -> anyhow::Result<()> {
        let Started { journal, done } = started;
        let lines = lines
            .into_inner()
            .map_err(|_| anyhow::anyhow!("the records' lock is poisoned"))?;
        let mut ordered: Vec<&str> = Vec::with_capacity(self.specs.len() * self.variants.len());
        for v in &self.variants {
            for s in &self.specs {
                let key = (v.clone(), s.id.clone());
                let line = lines
                    .get(&key)
                    .map(String::as_str)
                    .or_else(|| done.get(&key).map(|t| t.line.as_str()))
                    .with_context(|| format!("no record of trial {} of {v}", s.id))?;
                ordered.push(line);
            }
        }
        drop(journal);
        write_trials(&self.a.out, ordered)?;
        Ok(())
    }

    /// Writes table.md and summary.json from every variant's records; returns the table's
    /// text and the `{"variant": {"cs": {"3": {"trials", "success"}}}}` JSON.
    fn write_table(
        &self,
        all: &[(String, Vec<TrialRecord>)],
    ) -> anyhow::Result<(String, serde_json::Value)> {
        let out = &self.a.out;
        let summaries: Vec<(String, VariantSummary)> = all
            .iter()
            .map(|(v, rs)| (v.clone(), summarise(rs)))
            .collect();
        let table = table_text(&summaries);
        write_atomic_bytes(&out.join("table.md"), table.as_bytes())?;
        let json = summary_json(&summaries)?;
        write_atomic_bytes(
            &out.join("summary.json"),
            serde_json::to_string_pretty(
                &serde_json::json!({"table": json, "summaries": summaries.iter().map(|(v, s)| (v.clone(), s)).collect::<BTreeMap<_, _>>()}),
            )?
            .as_bytes(),
        )?;
        Ok((table, json))
    }
}

/// `{"variant": {"cs": {"3": {"trials", "success"}}}}` of the summaries.
fn summary_json(summaries: &[(String, VariantSummary)]) -> anyhow::Result<serde_json::Value> {
    let mut json = serde_json::Map::new();
    for (v, s) in summaries {
        let mut tasks = serde_json::Map::new();
        for (t, m) in &s.cells {
            let cells: BTreeMap<String, serde_json::Value> = m
                .iter()
                .map(|(n, c)| {
                    (
                        n.to_string(),
                        serde_json::json!({"trials": c.trials, "success": c.success}),
                    )
                })
                .collect();
            tasks.insert(t.name().into(), serde_json::to_value(cells)?);
        }
        json.insert(v.clone(), serde_json::Value::Object(tasks));
    }
    Ok(serde_json::Value::Object(json))
}
