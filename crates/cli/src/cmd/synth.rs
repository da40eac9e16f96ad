//! `mtgrasp synth`: simulate piles of objects and write a labelled data set (wiring only;
//! the simulator is `mtgrasp-sim`).

use super::data::FormatArg;
use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mtgrasp_data::DatasetFormat;
use mtgrasp_sim::camera::CameraModel;
use mtgrasp_sim::{PileConfig, PileKind, SynthOptions, class_indices, synthesize};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `mtgrasp synth`.
#[derive(Args)]
pub struct SynthArgs {
    /// Layout to write: `vmrd` (piles, boxes, relations, grasps) or `cornell` (single
    /// objects, grasp rectangles).
    #[arg(value_enum)]
    pub format: FormatArg,
    /// Number of scenes (simulated piles).
    #[arg(long)]
    pub scenes: u64,
    /// Pile kind: cluttered, stacking, invisible, single, or mixed (cluttered / stacking
    /// / invisible drawn per pile). Default: mixed for vmrd, single for cornell.
    #[arg(long, value_parser = parse_kind)]
    pub kind: Option<PileKind>,
    /// Run seed: the same seed gives byte-identical output on any thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Objects per scene, `MIN-MAX` or `N` (VMRD piles have 2-5).
    #[arg(long, default_value = "2-5", value_parser = parse_range)]
    pub objects: (u32, u32),
    /// Draw objects from these classes only, comma-separated VMRD class names
    /// (`box,apple,cup,"mobile phone"`); the data set still lists all 31 classes. Mixed
    /// and invisible scenes need a cover (towel, paper, notebook, box) and an object that
    /// fits under it (apple, pen, mouse, ...) in the list. Default: all 31 classes.
    #[arg(long, value_name = "NAMES")]
    pub classes: Option<String>,
    /// Draw the piles as `sim-bench` draws them, so that a network learns the task's
    /// distribution: its ten classes (the demo's eight and the flat covers notebook and
    /// towel), grasp labels for the robot's 75 mm gripper (4 mm clearance, checked at its
    /// descent depth) and its 320 grasp candidates per object
    /// (`mtgrasp_closed_loop::BenchConfig::new`). Kind, objects, size and attempts still
    /// come from their flags.
    #[arg(long, conflicts_with_all = ["classes", "max_opening", "jaw"])]
    pub bench_piles: bool,
    /// Image size `WxH`; the RealSense-like intrinsics scale with it.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Keep scenes already written in the folder (same seed) and make only the missing
    /// ones.
    #[arg(long)]
    pub resume: bool,
    /// Write into a folder that already holds files even without --resume, replacing the
    /// scenes of the same ids (a new run otherwise refuses such a folder).
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Share of scenes in the VMRD `test` image set.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = 0.1)]
    pub test_fraction: f32,
    /// Tries per scene when it does not settle or does not meet its kind.
    #[arg(long, default_value_t = 4)]
    pub attempts: u32,
    /// Gripper: largest opening, metres.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = 0.10)]
    pub max_opening: f32,
    /// Gripper: jaw (finger pad) size, metres.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = 0.02)]
    pub jaw: f32,
    /// Negative grasps kept per object (Cornell `cneg`; default 4 for cornell, 0 for vmrd,
    /// which has positives only).
    #[arg(long)]
    pub negatives: Option<u32>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

fn parse_kind(s: &str) -> Result<PileKind, String> {
    s.parse()
}

fn parse_range(s: &str) -> Result<(u32, u32), String> {
    super::parse_count_range(s, None)
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    super::parse_image_size(s, (8, 8), (8192, 8192))
}

/// Runs the subcommand.
pub fn run(a: SynthArgs) -> anyhow::Result<ExitCode> {
    let format: DatasetFormat = a.format.into();
    let kind = a.kind.unwrap_or(match format {
        DatasetFormat::Vmrd => PileKind::Mixed,
        DatasetFormat::Cornell => PileKind::Single,
    });
    let classes = match &a.classes {
        Some(list) => {
            let names: Vec<&str> = list.split(',').collect();
            Some(class_indices(&names).context("--classes")?)
        }
        None => None,
    };
    let mut pile = if a.bench_piles {
        let mut p = mtgrasp_closed_loop::BenchConfig::new(a.size.0, a.size.1)?.pile;
        p.kind = kind;
        p.objects = a.objects;
        p.max_attempts = a.attempts;
        p
    } else {
        let mut p = PileConfig {
            kind,
            objects: a.objects,
            max_attempts: a.attempts,
            classes,
            ..PileConfig::default()
        };
        p.grasps.gripper.max_opening = a.max_opening;
        p.grasps.gripper.jaw_size = a.jaw;
        p
    };
    pile.camera.intrinsics = CameraModel::realsense_d435(a.size.0, a.size.1);
    pile.grasps.negatives_per_object = a.negatives.unwrap_or(match format {
        DatasetFormat::Vmrd => 0,
        DatasetFormat::Cornell => 4,
    });
    let opts = SynthOptions {
        format,
        piles: a.scenes,
        seed: a.seed,
        pile,
        test_fraction: a.test_fraction,
        resume: a.resume,
    };
    opts.validate()?;
    // A data set is never written over by accident (mtgrasp_data::outputs): a folder that
    // is not empty needs --resume (an interrupted first run has no synth.json yet) or
    // --force.
    mtgrasp_data::outputs::check_run_folder(
        &a.out,
        &mtgrasp_data::outputs::RunFolderRule {
            command: "synth",
            flag: "--out",
            run_file: "synth.json",
            resume: a.resume,
            force: a.force,
            resume_without_run_file: true,
        },
    )?;
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(a.scenes)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} scenes  {per_sec}  ETA {eta}",
        )
        .context("progress bar template")?,
    );
    let start = Instant::now();
    let summary = synthesize(&opts, &a.out, a.threads, &|_| bar.inc(1))
        .with_context(|| format!("synthesising into {}", a.out.display()))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let made = summary.written.max(1) as f64;
    println!(
        "{} scenes written to {} in {secs:.1} s ({:.1} scenes/s){}",
        summary.written,
        a.out.display(),
        made / secs.max(1e-9),
        if summary.skipped > 0 {
            format!(", {} already there", summary.skipped)
        } else {
            String::new()
        }
    );
    let kinds: Vec<String> = summary
        .kinds
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    println!("  kinds:      {}", kinds.join(", "));
    println!(
        "  objects:    {} in the worlds, {} annotated ({} difficult)",
        summary.objects, summary.annotated, summary.difficult
    );
    println!(
        "  grasps:     {} positive, {} negative",
        summary.grasps, summary.negatives
    );
    println!("  relations:  {}", summary.relations);
    println!(
        "  retried:    {} scenes; unsettled after {} tries: {}; kind not met: {}",
        summary.retried, opts.pile.max_attempts, summary.unsettled, summary.kind_missed
    );
    if format == DatasetFormat::Vmrd {
        println!(
            "  image sets: trainval {}, test {}",
            summary.piles - summary.test,
            summary.test
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argument_parsers() {
        assert_eq!(parse_range("2-5"), Ok((2, 5)));
        assert_eq!(parse_range("3"), Ok((3, 3)));
        assert!(parse_range("5-2").is_err());
        assert!(parse_range("0-2").is_err());
        assert!(parse_range("a-b").is_err());
        assert_eq!(parse_size("160x120"), Ok((160, 120)));
        assert!(parse_size("160").is_err());
        assert!(parse_size("1x1").is_err());
        assert!(parse_kind("invisible").is_ok());
    }

    fn try_args(line: &[&str]) -> Result<SynthArgs, clap::Error> {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            synth: SynthArgs,
        }
        let mut full = vec!["synth"];
        full.extend_from_slice(line);
        <Cli as clap::Parser>::try_parse_from(full).map(|c| c.synth)
    }

    fn args(line: &[&str]) -> SynthArgs {
        try_args(line).unwrap()
    }

    #[test]
    fn classes_option_restricts_the_objects_and_names_bad_classes() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("d");
        let out_arg = out.to_str().unwrap();
        let common = ["vmrd", "--scenes", "4", "--size", "160x120", "--quiet"];
        let mut line = common.to_vec();
        line.extend([
            "--classes",
            "towel, Apple,cup,mobile phone",
            "--out",
            out_arg,
        ]);
        assert_eq!(run(args(&line)).unwrap(), ExitCode::SUCCESS);
        let ds = mtgrasp_data::Dataset::load(&out).unwrap();
        assert_eq!(
            ds.classes.len(),
            31,
            "the data set keeps the VMRD class list"
        );
        let allowed = ["towel", "apple", "cup", "mobile phone"];
        let mut objects = 0;
        for s in &ds.samples {
            for o in &s.objects {
                assert!(allowed.contains(&ds.classes[o.class].as_str()));
                objects += 1;
            }
        }
        assert!(objects > 4);

        let mut line = common.to_vec();
        line.extend(["--classes", "apple,spoon", "--out", out_arg]);
        let e = format!("{:#}", run(args(&line)).unwrap_err());
        assert!(e.contains("--classes") && e.contains("\"spoon\""), "{e}");
        // Mixed scenes hide objects under covers: a list without one is refused.
        let mut line = common.to_vec();
        line.extend(["--classes", "apple,cup", "--out", out_arg]);
        let e = format!("{:#}", run(args(&line)).unwrap_err());
        assert!(e.contains("cover"), "{e}");
        line.extend(["--kind", "cluttered"]);
        let other = dir.path().join("e");
        *line.iter_mut().find(|s| **s == out_arg).unwrap() = other.to_str().unwrap();
        assert_eq!(run(args(&line)).unwrap(), ExitCode::SUCCESS);
    }

    /// `--bench-piles` draws sim-bench's piles: only its ten classes, grasps no wider
    /// than its robot's 75 mm gripper opens (minus the clearance), and it refuses
    /// --classes beside it.
    #[test]
    fn bench_piles_are_the_benchs_classes_and_gripper() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("d");
        let out_arg = out.to_str().unwrap();
        let line = [
            "vmrd",
            "--scenes",
            "6",
            "--size",
            "160x120",
            "--bench-piles",
            "--quiet",
            "--out",
            out_arg,
        ];
        assert_eq!(run(args(&line)).unwrap(), ExitCode::SUCCESS);
        let ds = mtgrasp_data::Dataset::load(&out).unwrap();
        let bench = mtgrasp_closed_loop::DEFAULT_CLASSES;
        let mut objects = 0;
        for s in &ds.samples {
            for o in &s.objects {
                assert!(bench.contains(&ds.classes[o.class].as_str()));
                objects += 1;
            }
        }
        assert!(objects > 6);
        let cfg = mtgrasp_closed_loop::BenchConfig::new(160, 120).unwrap();
        assert_eq!(cfg.pile.grasps.gripper.max_opening, 0.075);
        let synth_json = std::fs::read_to_string(out.join("synth.json")).unwrap();
        assert!(synth_json.contains("0.075"), "{synth_json}");

        let mut line = line.to_vec();
        line.extend(["--classes", "apple,towel"]);
        let e = try_args(&line).err().unwrap().to_string();
        assert!(
            e.contains("--bench-piles") || e.contains("--classes"),
            "{e}"
        );
    }
}
