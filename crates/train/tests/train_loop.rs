//! The training loop end to end on a tiny synthetic Cornell set: checkpoints, resume and
//! interruption give the same run as training straight through; bad input is refused with
//! clear errors.

use mtgrasp_data::augment::AugmentConfig;
use mtgrasp_model::{InputMode, ModelConfig};
use mtgrasp_train::TrainError;
use mtgrasp_train::checkpoint::{MODEL_FILE, checkpoint_dir};
use mtgrasp_train::config::{SplitKind, TrainConfig};
use mtgrasp_train::trainer::{Outcome, RunSummary, TrainOptions, train};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, atomic::AtomicBool};

/// Model initialisation draws from burn's process-wide generator: runs that must start
/// from the same weights must not interleave their initialisation.
static INIT: Mutex<()> = Mutex::new(());

mod common;
use common::{config, read_weights};

fn data(dir: &Path, depth: bool) -> PathBuf {
    let d = dir.join("data");
    std::fs::create_dir_all(&d).unwrap();
    mtgrasp_testutil::synthetic::write_tiny_cornell(&d, 8, 80, 3, depth).unwrap();
    d
}

fn quiet<'a>() -> TrainOptions<'a> {
    TrainOptions {
        quiet: true,
        ..TrainOptions::default()
    }
}

/// [`quiet`], resuming the run in the output folder.
fn resuming<'a>() -> TrainOptions<'a> {
    TrainOptions {
        resume: true,
        ..quiet()
    }
}

/// Trains `cfg` as if read from `test.toml`.
fn run(cfg: &TrainConfig, options: TrainOptions<'_>) -> Result<RunSummary, TrainError> {
    train(cfg, Path::new("test.toml"), options)
}

/// The error message of a run that must fail.
fn run_error(cfg: &TrainConfig, options: TrainOptions<'_>) -> String {
    run(cfg, options).unwrap_err().to_string()
}

fn assert_same_weights(a: &Path, b: &Path) {
    let (wa, wb) = (read_weights(a), read_weights(b));
    assert_eq!(wa.len(), wb.len());
    for ((na, va), (nb, vb)) in wa.iter().zip(&wb) {
        assert_eq!(na, nb);
        for (x, y) in va.iter().zip(vb) {
            assert!(
                (x - y).abs() <= 1e-4 * (1.0 + x.abs()),
                "{na}: {x} vs {y} ({} vs {})",
                a.display(),
                b.display()
            );
        }
    }
}

fn last_weights(out: &Path) -> PathBuf {
    checkpoint_dir(out, "last").join(MODEL_FILE)
}

#[test]
fn resume_and_interrupt_continue_the_same_run() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let straight = root.path().join("straight");
    let split_run = root.path().join("split");
    let stopped = root.path().join("stopped");

    // Two epochs straight through.
    let a = {
        let _g = INIT.lock().unwrap();
        run(&config(&d, &straight, 2), quiet()).unwrap()
    };
    assert_eq!(a.outcome, Outcome::Finished);
    assert_eq!(a.state.epochs_done, 2);
    assert_eq!(a.state.step, 6, "6 training images, batch 2, 2 epochs");
    assert_eq!(a.state.history.len(), 2);
    assert_eq!(
        a.state.history[1].lr, 5e-3,
        "the schedule halves after epoch 1"
    );
    assert!(a.state.history[1].metric("cornell_accuracy").is_some());
    for f in ["config.toml", "metrics.csv", "curves.png", "split.tsv"] {
        assert!(straight.join(f).is_file(), "{f}");
    }
    assert!(checkpoint_dir(&straight, "best").join(MODEL_FILE).is_file());
    let csv = std::fs::read_to_string(straight.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with("epoch,step,lr,images,loss_total,loss_gd_box"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 3);

    // One epoch, then a resumed second one.
    {
        let _g = INIT.lock().unwrap();
        let one = run(&config(&d, &split_run, 1), quiet()).unwrap();
        assert_eq!(one.state.epochs_done, 1);
    }
    let resumed = run(&config(&d, &split_run, 2), resuming()).unwrap();
    assert_eq!(resumed.state.step, 6);
    assert_same_weights(&last_weights(&straight), &last_weights(&split_run));
    let (la, lb) = (&a.state.history[1], &resumed.state.history[1]);
    for (name, v) in &la.losses {
        let w = lb.loss(name).unwrap();
        assert!(
            (v - w).abs() <= 1e-4 * (1.0 + v.abs()),
            "{name}: {v} vs {w}"
        );
    }

    // Stopped in the middle of epoch 2 (as Ctrl-C does), then resumed.
    let stop = Arc::new(AtomicBool::new(false));
    {
        let _g = INIT.lock().unwrap();
        let flag = stop.clone();
        let r = run(
            &config(&d, &stopped, 2),
            TrainOptions {
                stop: stop.clone(),
                quiet: true,
                resume: false,
                on_step: Some(Box::new(move |s| {
                    if s.step == 4 {
                        flag.store(true, Ordering::SeqCst);
                    }
                })),
                allow_config_change: false,
            },
        )
        .unwrap();
        assert_eq!(r.outcome, Outcome::Interrupted);
        assert_eq!(
            (r.state.epochs_done, r.state.batches_done, r.state.step),
            (1, 1, 4)
        );
    }
    let r = run(&config(&d, &stopped, 2), resuming()).unwrap();
    assert_eq!(r.outcome, Outcome::Finished);
    assert_eq!(r.state.step, 6);
    assert_same_weights(&last_weights(&straight), &last_weights(&stopped));
    let (la, lb) = (&a.state.history[1], &r.state.history[1]);
    let (x, y) = (la.loss("total").unwrap(), lb.loss("total").unwrap());
    assert!(
        (x - y).abs() <= 1e-4 * (1.0 + x.abs()),
        "epoch-2 loss {x} vs {y}"
    );

    // A finished run resumed with the same epochs has nothing to do.
    let again = run(&config(&d, &straight, 2), resuming()).unwrap();
    assert_eq!(again.state.step, 6);
}

#[test]
fn refuses_what_it_cannot_continue() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let out = root.path().join("run");
    {
        let _g = INIT.lock().unwrap();
        run(&config(&d, &out, 1), quiet()).unwrap();
    }
    // The same folder without --resume.
    let e = run_error(&config(&d, &out, 1), quiet());
    assert!(e.contains("--resume"), "{e}");
    // Nothing to resume.
    let e = run_error(&config(&d, &root.path().join("empty"), 1), resuming());
    assert!(e.contains("nothing to resume"), "{e}");
    // Another model configuration: refused with the difference shown, and even with
    // --allow-config-change the weights refuse to load, naming the field.
    let mut other = config(&d, &out, 2);
    other.model.backbone.width_multiplier = 0.25;
    let e = run_error(&other, resuming());
    assert!(
        e.contains("model.backbone.width_multiplier: 0.125 -> 0.25")
            && e.contains("--allow-config-change"),
        "{e}"
    );
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let e = run_error(
        &other,
        TrainOptions {
            allow_config_change: true,
            ..resuming()
        },
    );
    assert!(
        e.contains("width_multiplier") && e.contains(MODEL_FILE),
        "{e}"
    );
    // A refused resume never rewrites config.toml; a change of the validation schedule
    // resumes only when allowed, and is recorded.
    assert_eq!(
        std::fs::read_to_string(out.join("config.toml")).unwrap(),
        saved
    );
    let mut every = config(&d, &out, 2);
    every.train.validate_every = 2;
    let e = run_error(&every, resuming());
    assert!(e.contains("train.validate_every: 1 -> 2"), "{e}");
    {
        let _g = INIT.lock().unwrap();
        let r = run(
            &every,
            TrainOptions {
                allow_config_change: true,
                ..resuming()
            },
        )
        .unwrap();
        assert_eq!(r.state.epochs_done, 2);
    }
    let log = std::fs::read_to_string(out.join("config-changes.txt")).unwrap();
    assert!(log.contains("train.validate_every: 1 -> 2"), "{log}");
    // Another seed changes the data order: refused.
    let mut other = config(&d, &out, 2);
    other.train.seed = 12;
    let e = run_error(&other, resuming());
    assert!(e.contains("seed"), "{e}");
    // A missing data folder is named.
    let e = run_error(
        &config(&root.path().join("nodata"), &root.path().join("x"), 1),
        quiet(),
    );
    assert!(e.contains("nodata"), "{e}");
}

#[test]
fn rgd_network_trains_and_needs_depth() {
    let root = tempfile::tempdir().unwrap();
    let with_depth = data(root.path(), true);
    let mut c = config(&with_depth, &root.path().join("rgd"), 1);
    c.model.input.mode = InputMode::Rgd;
    {
        let _g = INIT.lock().unwrap();
        let r = run(&c, quiet()).unwrap();
        assert_eq!(r.state.epochs_done, 1);
    }
    // The same network on a set without depth: the error names the sample and the need.
    let no_depth = root.path().join("nodepth");
    std::fs::create_dir_all(&no_depth).unwrap();
    mtgrasp_testutil::synthetic::write_tiny_cornell(&no_depth, 8, 80, 3, false).unwrap();
    c.data.path = no_depth;
    c.train.out = root.path().join("rgd2");
    let e = {
        let _g = INIT.lock().unwrap();
        run_error(&c, quiet())
    };
    assert!(e.contains("depth") && e.contains("pcd1"), "{e}");
}

#[test]
fn multi_task_network_trains_on_vmrd_format_and_is_scored_with_map_g() {
    let root = tempfile::tempdir().unwrap();
    let d = root.path().join("vmrd");
    mtgrasp_testutil::synthetic::write_tiny_vmrd(&d, 8, 64, 2).unwrap();
    let mut c = config(&d, &root.path().join("run"), 1);
    c.data.split = SplitKind::ImageSets;
    c.model = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
    c.augment = AugmentConfig::none();
    let r = {
        let _g = INIT.lock().unwrap();
        run(&c, quiet()).unwrap()
    };
    assert_eq!(r.state.train_ids.len(), 6);
    assert_eq!(r.state.test_ids, ["00007", "00008"]);
    let rec = &r.state.history[0];
    let names: Vec<&str> = rec.validation.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names[0], "map_g");
    assert!(names.contains(&"relation_or"), "{names:?}");
    let losses: Vec<&str> = rec.losses.iter().map(|(n, _)| n.as_str()).collect();
    for t in ["total", "od_box", "od_cc", "od_fc", "gd_theta", "gd_class"] {
        assert!(losses.contains(&t), "{t} missing from {losses:?}");
    }
    // Another class list than the data set's is refused.
    c.model.classes.truncate(5);
    c.model.classes.swap(0, 1);
    c.train.out = root.path().join("run2");
    let e = run_error(&c, quiet());
    assert!(e.contains("classes"), "{e}");
}

/// The same run twice gives byte-identical checkpoints: the weights (tensors, and the
/// metadata in a stable order), the optimiser state and the parameter ids (stable ids,
/// tensors in name order). (The run state records wall-clock times, so it differs.)
#[test]
fn checkpoints_are_byte_reproducible() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    for out in [&a, &b] {
        let _g = INIT.lock().unwrap();
        run(&config(&d, out, 1), quiet()).unwrap();
    }
    for file in [MODEL_FILE, "optimizer.bpk", "param_ids.json"] {
        let read = |out: &Path| std::fs::read(checkpoint_dir(out, "last").join(file)).unwrap();
        let (x, y) = (read(&a), read(&b));
        let at = x.iter().zip(&y).position(|(p, q)| p != q).unwrap_or(0);
        assert!(
            x == y,
            "{file} differs between two identical runs (at byte {at}: {:?} vs {:?})",
            String::from_utf8_lossy(&x[at.saturating_sub(60)..(at + 40).min(x.len())]),
            String::from_utf8_lossy(&y[at.saturating_sub(60)..(at + 40).min(y.len())])
        );
    }
}

fn distance(a: &Path, b: &Path) -> f64 {
    read_weights(a)
        .iter()
        .zip(&read_weights(b))
        .flat_map(|((_, x), (_, y))| x.iter().zip(y).map(|(p, q)| f64::from(p - q).powi(2)))
        .sum::<f64>()
        .sqrt()
}

/// `train.init` starts from a weights file: the fine-tuned run ends nearer the weights it
/// started from than a run from scratch with the same seed does (which, without the
/// init, it would equal byte for byte); weights of another model configuration are
/// refused naming the difference, and a missing file is refused before any work.
#[test]
fn a_run_starts_from_init_weights_and_refuses_other_models() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let (pre, fine, scratch) = (
        root.path().join("pre"),
        root.path().join("fine"),
        root.path().join("scratch"),
    );
    let mut pre_cfg = config(&d, &pre, 2);
    pre_cfg.train.seed = 3;
    {
        let _g = INIT.lock().unwrap();
        run(&pre_cfg, quiet()).unwrap();
    }
    let mut fine_cfg = config(&d, &fine, 1);
    fine_cfg.train.init = Some(last_weights(&pre));
    {
        let _g = INIT.lock().unwrap();
        run(&fine_cfg, quiet()).unwrap();
        run(&config(&d, &scratch, 1), quiet()).unwrap();
    }
    let from_init = distance(&last_weights(&fine), &last_weights(&pre));
    let from_scratch = distance(&last_weights(&scratch), &last_weights(&pre));
    assert!(
        from_init < 0.5 * from_scratch,
        "fine-tuned {from_init} vs scratch {from_scratch} from the initial weights"
    );

    let mut other = config(&d, &root.path().join("other"), 1);
    other.model = ModelConfig::tiny_cornell(64, InputMode::Rgd);
    other.train.init = Some(last_weights(&pre));
    // it reseeds burn's generator before it reads the file: hold the lock
    let e = {
        let _g = INIT.lock().unwrap();
        run_error(&other, quiet())
    };
    assert!(e.contains("another model configuration"), "{e}");
    assert!(e.contains("input.mode"), "{e}");

    let mut missing = config(&d, &root.path().join("missing"), 1);
    missing.train.init = Some(root.path().join("nope.safetensors"));
    let e = {
        let _g = INIT.lock().unwrap();
        run_error(&missing, quiet())
    };
    assert!(e.contains("nope.safetensors"), "{e}");
    assert!(!root.path().join("missing").join("checkpoints").exists());
}

/// `train.conv = "gemm"` trains the same network as burn's convolutions: an epoch of SGD
/// steps gives the same losses to 1e-3.
#[test]
fn gemm_convolutions_train_the_same_network() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let (a, b) = (root.path().join("burn"), root.path().join("gemm"));
    let mut cfg_b = config(&d, &b, 1);
    cfg_b.train.conv = mtgrasp_model::gemm_conv::TrainingConv::Gemm;
    {
        let _g = INIT.lock().unwrap();
        run(&config(&d, &a, 1), quiet()).unwrap();
        run(&cfg_b, quiet()).unwrap();
    }
    // The paths' gradients differ in float rounding (1e-4 relative, gemm_conv's tests);
    // through batch norm on batches of two the weights drift apart by up to 1e-3 in
    // three steps, so the losses are compared, to 1e-3.
    let losses = |out: &Path| -> Vec<f64> {
        let text = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        lines
            .flat_map(|l| {
                l.split(',')
                    .zip(&head)
                    .filter(|(_, h)| h.starts_with("loss_"))
                    .filter_map(|(v, _)| v.parse::<f64>().ok())
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let (la, lb) = (losses(&a), losses(&b));
    assert!(!la.is_empty() && la.len() == lb.len(), "{la:?} {lb:?}");
    for (x, y) in la.iter().zip(&lb) {
        assert!(
            (x - y).abs() <= 1e-3 * x.abs().max(1e-3),
            "losses {la:?} vs {lb:?}"
        );
    }
    assert_eq!(
        mtgrasp_model::gemm_conv::training_conv(),
        mtgrasp_model::gemm_conv::TrainingConv::Gemm,
        "the switch is the training thread's"
    );
}

/// `data.extra_train`: another data set's images join training (its `trainval` set when it
/// has one), never validation; clashing ids and other classes are refused.
#[test]
fn extra_training_sets_join_training_only() {
    use mtgrasp_data::vmrd::{ImageSet, write_dataset};
    let root = tempfile::tempdir().unwrap();
    let main = root.path().join("main");
    mtgrasp_testutil::synthetic::write_tiny_vmrd(&main, 8, 64, 2).unwrap();
    // The extra set: 4 piles with ids of their own, all listed in its trainval but one.
    let raw = root.path().join("raw");
    mtgrasp_testutil::synthetic::write_tiny_vmrd(&raw, 4, 64, 3).unwrap();
    let mut ds = mtgrasp_data::Dataset::load(&raw).unwrap();
    for s in &mut ds.samples {
        s.id = format!("loop-{}", s.id);
    }
    let extra = root.path().join("extra");
    let listed: Vec<String> = ds.samples[..3].iter().map(|s| s.id.clone()).collect();
    write_dataset(&extra, &ds, &[ImageSet::new("trainval", listed.clone())]).unwrap();
    let mut c = config(&main, &root.path().join("run"), 1);
    c.data.split = SplitKind::ImageSets;
    c.data.extra_train = vec![extra.clone()];
    let split = mtgrasp_train::trainer::load_split(&c).unwrap();
    assert_eq!(split.train_ids.len(), 6 + 3, "{:?}", split.train_ids);
    assert!(listed.iter().all(|id| split.train_ids.contains(id)));
    assert!(!split.train_ids.contains(&"loop-00004".to_string()));
    assert_eq!(split.test_ids, ["00007", "00008"]);
    assert!(split.dataset.sample("loop-00001").is_some());
    // The same ids twice: refused, naming both sets.
    c.data.extra_train = vec![raw.clone()];
    let e = mtgrasp_train::trainer::load_split(&c)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("also in") && e.contains("00001"), "{e}");
}

/// A run written by an older version, whose config.toml lacks a setting added since (at
/// its default), resumes without --allow-config-change: the saved file is read through
/// the current configuration before the two are compared.
#[test]
fn a_run_without_a_newer_default_setting_resumes() {
    let root = tempfile::tempdir().unwrap();
    let d = data(root.path(), false);
    let out = root.path().join("old");
    {
        let _g = INIT.lock().unwrap();
        run(&config(&d, &out, 1), quiet()).unwrap();
    }
    let path = out.join("config.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("conv = "), "{text}");
    let older: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("conv = "))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&path, older).unwrap();
    let r = run(&config(&d, &out, 2), resuming()).unwrap();
    assert_eq!(r.state.epochs_done, 2);
    assert!(!out.join("config-changes.txt").exists());
}
