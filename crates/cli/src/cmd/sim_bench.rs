//! `mtgrasp sim-bench`: the paper's robot experiments (cluttered, stacking, invisible
//! target) replayed closed-loop in the simulator, for several perception variants side by
//! side (wiring only: trials, robot and the oracle are `mtgrasp_sim::bench`; the network
//! is `mtgrasp_infer`).

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::RgbImage;
use mtgrasp_infer::Predictor;
use mtgrasp_scene::{PostprocessConfig, Scene};
use mtgrasp_sim::bench::{
    BenchConfig, Observation, Oracle, Perception, Summary, Task, TrialRecord, run_trials,
    summarise, table_text, trial_specs,
};
use mtgrasp_sim::class_indices;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `mtgrasp sim-bench`.
#[derive(Args)]
pub struct SimBenchArgs {
    /// Trained network for the `model` and `no-reasoning` variants (a `.safetensors`
    /// file, a checkpoint folder or a training run's folder).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Perception variants, comma-separated: model, oracle, no-reasoning. Default:
    /// all three with --weights, else oracle.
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
    /// Output folder: trials.jsonl, table.md, summary.json, trials/ID/ for --record.
    #[arg(long, default_value = "sim-bench-out")]
    pub out: PathBuf,
    /// Print `{"variant": {"cs": {"3": {"trials", "success"}}}}` instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Trial ids to record (every step's picture and world state), e.g. `is-4-000`;
    /// repeatable or comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub record: Vec<String>,
    /// Moves (grasp attempts) per trial before it fails.
    #[arg(long, default_value_t = 10)]
    pub max_moves: u32,
    /// Gripper: largest opening, metres (the paper's Baxter: 0.075).
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = 0.075)]
    pub max_opening: f32,
    /// Act on objects and grasps scoring above this.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = super::DEFAULT_MIN_SCORE)]
    pub min_score: f32,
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
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_range(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected MIN-MAX or N, got {s:?}");
    let (lo, hi) = match s.split_once('-') {
        Some((a, b)) => (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse().map_err(|_| bad())?;
            (n, n)
        }
    };
    if lo == 0 || hi < lo || hi > 20 {
        return Err(format!("object range {s:?}: need 1 <= MIN <= MAX <= 20"));
    }
    Ok((lo, hi))
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WxH like 320x240, got {s:?}");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(64..=1920).contains(&w) || !(48..=1440).contains(&h) {
        return Err(format!("image size {s:?} out of range (64x48..1920x1440)"));
    }
    Ok((w, h))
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

/// Runs the subcommand.
pub fn run(a: SimBenchArgs) -> anyhow::Result<ExitCode> {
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
    cfg.min_score = a.min_score;
    cfg.robot.max_opening = a.max_opening;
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
    let mut variants: Vec<String> = if a.perception.is_empty() {
        if a.weights.is_some() {
            vec!["model".into(), "oracle".into(), "no-reasoning".into()]
        } else {
            vec!["oracle".into()]
        }
    } else {
        a.perception
            .iter()
            .map(|s| s.trim().to_lowercase())
            .collect()
    };
    variants.dedup();
    for v in &variants {
        if !["model", "oracle", "no-reasoning"].contains(&v.as_str()) {
            bail!("unknown perception {v:?} (model, oracle, no-reasoning)");
        }
    }
    let needs_model = variants.iter().any(|v| v != "oracle");
    let predictor = match (&a.weights, needs_model) {
        (Some(w), true) => {
            let device = mtgrasp_model::device_from_name(&a.device)?;
            let (p, file) = Predictor::load(w, device, PostprocessConfig::default())
                .with_context(|| format!("loading --weights {}", w.display()))?;
            if !a.quiet {
                eprintln!("network: {}", file.display());
            }
            Some(Mutex::new(p))
        }
        (None, true) => bail!("the model and no-reasoning perceptions need --weights"),
        _ => None,
    };
    let specs = trial_specs(&cfg);
    for id in &a.record {
        if !specs.iter().any(|s| &s.id == id) {
            bail!("--record {id:?} is not a trial of this run (ids look like cs-3-000)");
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let oracle = Oracle {
        jaw_size: cfg.robot.jaw_size,
    };
    let mut all: Vec<(String, Vec<TrialRecord>)> = Vec::new();
    for v in &variants {
        let model;
        let perception: &dyn Perception = match v.as_str() {
            "oracle" => &oracle,
            name => {
                model = ModelPerception {
                    predictor: predictor.as_ref().context("no network")?,
                    reasoning: name == "model",
                };
                &model
            }
        };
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
        bar.set_prefix(v.clone());
        let t0 = Instant::now();
        let out = &a.out;
        let record = |s: &mtgrasp_sim::bench::TrialSpec| {
            a.record
                .contains(&s.id)
                .then(|| out.join("trials").join(&s.id).join(v))
        };
        let progress = || bar.inc(1);
        let records = run_trials(&cfg, &specs, perception, a.threads, &record, &progress)?;
        bar.finish_and_clear();
        if !a.quiet && !a.json {
            eprintln!(
                "{v}: {} trials in {:.1} s",
                records.len(),
                t0.elapsed().as_secs_f64()
            );
        }
        all.push((v.clone(), records));
    }
    let mut jsonl = std::io::BufWriter::new(
        std::fs::File::create(a.out.join("trials.jsonl")).context("creating trials.jsonl")?,
    );
    for (_, rs) in &all {
        for r in rs {
            serde_json::to_writer(&mut jsonl, r)?;
            jsonl.write_all(b"\n")?;
        }
    }
    jsonl.flush()?;
    let summaries: Vec<(String, Summary)> = all
        .iter()
        .map(|(v, rs)| (v.clone(), summarise(rs)))
        .collect();
    let table = table_text(&summaries);
    std::fs::write(a.out.join("table.md"), &table)?;
    let mut json = serde_json::Map::new();
    for (v, s) in &summaries {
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
    let json = serde_json::Value::Object(json);
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(
            &serde_json::json!({"table": json, "summaries": summaries.iter().map(|(v, s)| (v.clone(), s)).collect::<BTreeMap<_, _>>()}),
        )?,
    )?;
    if a.json {
        println!("{json}");
    } else {
        print!("{table}");
        println!("records: {}", a.out.join("trials.jsonl").display());
    }
    Ok(ExitCode::SUCCESS)
}
