//! `mtgrasp demo`: the whole pipeline on simulated piles, as a chain of the real
//! subcommands (each printed before it runs, so it can be typed by hand).
//!
//! By default it takes about a minute and uses the built-in model (`models/vmrd-sim`):
//!
//! 1. `mtgrasp synth vmrd` — fresh test piles (cluttered, stacking, invisible-target
//!    scenes) of the model's classes, from a seed that did not make its training piles;
//! 2. `mtgrasp predict` — the built-in network on them: predictions file, annotated
//!    pictures and the pick plan for a target class;
//! 3. `mtgrasp eval vmrd` — mAPg, detection mAP and relation OR / OP / IA (by object
//!    count) on those piles.
//!
//! `mtgrasp demo --train` trains instead: it simulates a training set as well (8 of the 31
//! VMRD classes, [`DEMO_CLASSES`], with a train / test image set) and trains the small
//! multi-task network of `configs/vmrd-demo.toml` on it before predicting (about 14
//! minutes on 2 cores).
//!
//! Every step resumes: running the demo again continues a stopped synth or training run
//! and redoes only the cheap steps.

use anyhow::Context;
use clap::Args;
use mtgrasp_data::{Dataset, DatasetFormat, atomic::write_atomic_bytes, vmrd};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The demo's training configuration shipped in `configs/`, the demo's starting point.
const VMRD_DEMO: &str = include_str!("../../configs/vmrd-demo.toml");

/// The classes of the demo's piles: 8 of the 31 VMRD classes that differ in shape and
/// colour and that the simulated gripper can grasp (flat, wide towels, paper and notebooks
/// mostly get no grasp), with a cover (box) and objects that fit under it (apple, tape,
/// screwdriver) for the invisible-target scenes. A CPU learns them in minutes; all 31 need
/// far more data and training (`--classes all`).
pub const DEMO_CLASSES: &str = "box,banana,apple,cup,screwdriver,tape,bottle,umbrella";

/// The seed `models/train.sh vmrd-sim` simulates the built-in model's training piles
/// from: the built-in demo refuses it, so that its test piles are unseen.
pub const BUILTIN_TRAINING_SEED: u64 = 7;

/// Arguments of `mtgrasp demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder (data set, training run, predictions, pictures).
    #[arg(long, value_name = "DIR", default_value = "mtgrasp-demo")]
    pub out: PathBuf,
    /// Train a network from scratch on freshly simulated piles (about 14 minutes) instead
    /// of using the built-in model.
    #[arg(long)]
    pub train: bool,
    /// The network to demonstrate instead of the built-in `models/vmrd-sim` (a weights
    /// file, checkpoint folder or training run).
    #[arg(long, value_name = "DIR_OR_FILE", conflicts_with = "train")]
    pub weights: Option<PathBuf>,
    /// Simulated scenes: the test piles (default 200), or with --train the whole data set
    /// (default 1500, 10% of it for testing).
    #[arg(long)]
    pub scenes: Option<u64>,
    /// Classes of the simulated objects (comma-separated VMRD class names), or `all` for
    /// the 31 VMRD classes. The default is the 8 the built-in model was trained on
    /// (`models/train.sh vmrd-sim` uses the same list) and what --train trains on.
    #[arg(long, default_value = DEMO_CLASSES)]
    pub classes: String,
    /// With --train: training epochs.
    #[arg(long, requires = "train", default_value_t = 7)]
    pub epochs: u32,
    /// Seed of the simulation (and of the training run); default 1001, which did not make
    /// the built-in model's training piles, or 1 with --train.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Class to plan the picks for; by default the class that most often lies under
    /// another object in the test scenes.
    #[arg(long)]
    pub target: Option<String>,
    /// burn backend: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU).
    #[arg(long, default_value = "flex")]
    pub device: String,
}

impl DemoArgs {
    fn seed(&self) -> u64 {
        self.seed.unwrap_or(if self.train { 1 } else { 1001 })
    }

    fn scenes(&self) -> u64 {
        self.scenes.unwrap_or(if self.train { 1500 } else { 200 })
    }
}

/// Runs one step, printing its command line first; a failing step stops the demo.
fn step(args: &[String]) -> anyhow::Result<()> {
    println!("\n$ mtgrasp {}", args.join(" "));
    let code = crate::run_command_line(args)?;
    if code != ExitCode::SUCCESS {
        anyhow::bail!(
            "`mtgrasp {}` did not succeed",
            args.first().map_or("", String::as_str)
        );
    }
    Ok(())
}

fn arg(p: &Path) -> String {
    p.display().to_string()
}

/// The demo's training configuration: `configs/vmrd-demo.toml` with the demo's data set,
/// split (VMRD's own image sets), epochs, seed, device and output folder.
fn demo_config(a: &DemoArgs, data: &Path, run: &Path) -> anyhow::Result<String> {
    let mut table: toml::Table =
        toml::from_str(VMRD_DEMO).context("the built-in configs/vmrd-demo.toml")?;
    let section = |t: &mut toml::Table, name: &str| -> anyhow::Result<toml::Table> {
        match t.remove(name) {
            Some(toml::Value::Table(s)) => Ok(s),
            None => Ok(toml::Table::new()),
            Some(_) => anyhow::bail!("configs/vmrd-demo.toml: [{name}] is not a table"),
        }
    };
    let mut d = section(&mut table, "data")?;
    d.insert("path".into(), arg(data).into());
    d.insert("format".into(), "vmrd".into());
    d.insert("split".into(), "image-sets".into());
    table.insert("data".into(), d.into());
    let mut t = section(&mut table, "train")?;
    t.insert("epochs".into(), i64::from(a.epochs).into());
    t.insert("seed".into(), i64::try_from(a.seed()).unwrap_or(0).into());
    t.insert("device".into(), a.device.clone().into());
    t.insert("out".into(), arg(run).into());
    table.insert("train".into(), t.into());
    Ok(format!(
        "# Written by `mtgrasp demo` from configs/vmrd-demo.toml.\n{}",
        toml::to_string(&table)?
    ))
}

/// The class that most often has another object on top of it in the test scenes.
fn busiest_support_class(ds: &Dataset, test: &[String]) -> Option<String> {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for s in test.iter().filter_map(|id| ds.sample(id)) {
        for o in s.objects.iter().filter(|o| !o.children.is_empty()) {
            *counts.entry(ds.classes[o.class].as_str()).or_default() += 1;
        }
    }
    let best = counts
        .iter()
        .max_by_key(|(name, n)| (**n, std::cmp::Reverse(**name)))?;
    Some(best.0.to_string())
}

/// The classes `--classes` names (`all`: the 31 VMRD classes), checked against what the
/// simulator can make.
fn parse_classes(list: &str) -> anyhow::Result<Vec<String>> {
    if list.trim() == "all" {
        return Ok(mtgrasp_data::VMRD_CLASSES
            .iter()
            .map(|c| c.to_string())
            .collect());
    }
    let names: Vec<&str> = list.split(',').collect();
    mtgrasp_sim::pile::class_indices(&names).context("--classes")?;
    Ok(names.iter().map(|c| c.trim().to_string()).collect())
}

/// The demo's network (built-in unless --weights or --train) and the classes of its piles
/// (--classes), checked to be the network's.
fn network(a: &DemoArgs, run: &Path) -> anyhow::Result<(PathBuf, Vec<String>)> {
    let classes = parse_classes(&a.classes)?;
    if a.train {
        return Ok((run.to_path_buf(), classes));
    }
    let file = match &a.weights {
        Some(w) => mtgrasp_infer::weights::resolve_weights(w).context("--weights")?,
        None => mtgrasp_infer::BuiltinModel::VmrdSim.weights()?,
    };
    let info = mtgrasp_model::read_weights_info(&file)?;
    if info.config.classes.is_empty() || !info.config.od.enabled {
        anyhow::bail!(
            "{}: the demo needs a multi-task network (objects, relations, grasps); this one \
             detects grasps only",
            file.display()
        );
    }
    if let Some(c) = classes.iter().find(|c| !info.config.classes.contains(c)) {
        anyhow::bail!(
            "--classes: the network {} has no class {c:?}",
            file.display()
        );
    }
    Ok((file, classes))
}

/// Checks every argument before the first scene is made, so that a mistake is reported
/// at once and not after minutes of simulation: the output folder, the network, the
/// classes, the target (one of the classes), the seed, the device, the number of scenes
/// (the synthesiser's limits; with --train at least 2 so that both image sets get one)
/// and the training configuration made from them. Returns the network and its classes.
fn check_args(a: &DemoArgs, data: &Path, run: &Path) -> anyhow::Result<(PathBuf, Vec<String>)> {
    mtgrasp_data::atomic::check_output_folder(&a.out, "--out")?;
    let (weights, classes) = network(a, run)?;
    if let Some(t) = &a.target {
        mtgrasp_scene::Target::Class(t.clone())
            .check_known(&classes)
            .context("--target: the demo's piles hold only the network's classes")?;
    }
    if !a.train && a.weights.is_none() && a.seed() == BUILTIN_TRAINING_SEED {
        anyhow::bail!(
            "--seed {BUILTIN_TRAINING_SEED} made the built-in model's training piles \
             (models/train.sh): choose another seed so that the test piles are unseen"
        );
    }
    mtgrasp_model::device_from_name(&a.device).context("--device")?;
    let least = if a.train { 2 } else { 1 };
    if !(least..=9_999_999).contains(&a.scenes()) {
        anyhow::bail!(
            "--scenes must be {least} to 9,999,999{}, got {}",
            if a.train {
                " (one pile at least for each of trainval and test)"
            } else {
                ""
            },
            a.scenes()
        );
    }
    if a.train {
        let text = demo_config(a, data, run)?;
        mtgrasp_train::config::TrainConfig::from_toml(&text, &a.out.join("demo-train.toml"))?;
    }
    Ok((weights, classes))
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> anyhow::Result<ExitCode> {
    let data = a.out.join("data");
    let run = a.out.join("run");
    let (weights, classes) = check_args(&a, &data, &run)?;
    let images = a.out.join("test-images");
    let predict = a.out.join("predict");
    if a.train {
        println!(
            "mtgrasp demo --train: simulate {} piles, train a small multi-task network for {} \
             epochs, then detect, reason, grasp and plan on the held-out scenes (output in {})",
            a.scenes(),
            a.epochs,
            a.out.display()
        );
    } else {
        println!(
            "mtgrasp demo: simulate {} unseen piles (seed {}), run {} on them (detect, reason, \
             grasp, plan) and evaluate it (output in {}; `--train` trains a network instead)",
            a.scenes(),
            a.seed(),
            weights.display(),
            a.out.display()
        );
    }

    let mut synth: Vec<String> = ["synth", "vmrd", "--kind", "mixed", "--size", "320x240"]
        .map(String::from)
        .to_vec();
    if classes.len() < mtgrasp_data::VMRD_CLASSES.len() {
        synth.extend(["--classes".into(), classes.join(",")]);
    }
    synth.extend([
        "--scenes".into(),
        a.scenes().to_string(),
        "--seed".into(),
        a.seed().to_string(),
    ]);
    if !a.train {
        // every pile is a test pile: the network was trained elsewhere
        synth.extend(["--test-fraction".into(), "1".into()]);
    }
    synth.extend(["--out".into(), arg(&data)]);
    if data.join("synth.json").is_file() || data.join("World").is_dir() {
        synth.push("--resume".into());
    }
    step(&synth)?;

    if a.train {
        let config = a.out.join("demo-train.toml");
        write_atomic_bytes(&config, demo_config(&a, &data, &run)?.as_bytes())?;
        let mut train = vec!["train".into(), "--config".into(), arg(&config)];
        if run.join("checkpoints").join("last").is_dir() {
            train.push("--resume".into());
        }
        step(&train)?;
    }

    // The test images in a folder of their own, for `predict`.
    let ds = Dataset::load_as(&data, DatasetFormat::Vmrd)?;
    let test = vmrd::read_image_set(&data, "test")?;
    for id in &test {
        let src = vmrd::image_path(&data, id);
        let dst = images.join(src.file_name().context("image without a file name")?);
        if !dst.is_file() {
            let bytes =
                std::fs::read(&src).with_context(|| format!("reading {}", src.display()))?;
            write_atomic_bytes(&dst, &bytes)?;
        }
    }
    let target = match &a.target {
        Some(t) => t.clone(),
        None => busiest_support_class(&ds, &test).unwrap_or_else(|| "box".into()),
    };
    step(&[
        "predict".into(),
        "--weights".into(),
        arg(&weights),
        "--image".into(),
        arg(&images),
        "--target".into(),
        target.clone(),
        "--device".into(),
        a.device.clone(),
        "--out".into(),
        arg(&predict),
    ])?;

    let pred = predict.join("predictions.jsonl");
    step(&[
        "eval".into(),
        "vmrd".into(),
        "--data".into(),
        arg(&data),
        "--pred".into(),
        arg(&pred),
        "--image-set".into(),
        "test".into(),
        "--skip-classes-without-ground-truth".into(),
    ])?;

    let curves = if a.train {
        run.join("curves.png")
    } else {
        weights
            .parent()
            .map_or_else(|| PathBuf::from("curves.png"), |d| d.join("curves.png"))
    };
    println!(
        "\ndone. Look at:\n  {}/*.png       detections, paired grasps, relations, pick order \
         for \"{target}\"\n  {}/*.plan.json  the pick plans\n  {}      training curves\n  \
         mtgrasp data show {} --sample {} --out gt.png   (the ground truth of a test scene)",
        predict.display(),
        predict.display(),
        curves.display(),
        data.display(),
        test.first().map_or("00001", String::as_str),
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_config_is_a_valid_training_config() {
        let a = DemoArgs {
            out: "o".into(),
            train: true,
            weights: None,
            scenes: Some(10),
            classes: DEMO_CLASSES.into(),
            epochs: 3,
            seed: Some(5),
            target: None,
            device: "flex".into(),
        };
        let text = demo_config(&a, Path::new("o/data"), Path::new("o/run")).unwrap();
        let cfg =
            mtgrasp_train::config::TrainConfig::from_toml(&text, Path::new("demo.toml")).unwrap();
        assert_eq!(cfg.train.epochs, 3);
        assert_eq!(cfg.train.seed, 5);
        assert_eq!(cfg.data.path, PathBuf::from("o/data"));
        assert_eq!(cfg.train.out, PathBuf::from("o/run"));
        assert_eq!(cfg.data.split, mtgrasp_train::config::SplitKind::ImageSets);
    }
}
