//! The training loop: data, network, optimiser, schedule, validation, checkpoints, logs.

use crate::TrainError;
use crate::checkpoint::{
    Best, EpochProgress, RunState, STATE_FORMAT, checkpoint_dir, load_checkpoint, read_state,
    save_checkpoint,
};
use crate::config::{SplitKind, TrainConfig};
use crate::curves::write_curves;
use crate::history::{EpochRecord, write_metrics_csv};
use crate::optim::build_optimizer;
use crate::pipeline::{BatchMaker, SampleSet};
use crate::seeds::{Stream, derive_seed, epoch_order};
use crate::validate::{predict_set, primary_metric, score, validation_postprocess};
use burn::optim::{GradientsParams, ModuleOptimizer};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mtgrasp_data::split::Split;
use mtgrasp_data::{Dataset, Sample};
use mtgrasp_infer::Predictor;
use mtgrasp_model::{
    Device, LossValues, ModelConfig, MultiTaskNet, build_targets, device_from_name, loss,
    stack_inputs,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What one optimiser step reports to [`TrainOptions::on_step`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Epoch in progress (0-based).
    pub epoch: u32,
    /// Batch index in the epoch (0-based).
    pub batch: usize,
    /// Optimiser steps taken so far, this one included.
    pub step: u64,
    /// The batch's total loss.
    pub loss: f64,
}

/// A callback run after every optimiser step.
pub type StepHook<'a> = Box<dyn FnMut(&StepInfo) + 'a>;

/// How a run is driven from outside.
pub struct TrainOptions<'a> {
    /// Continue the run in the output folder from its `last` checkpoint.
    pub resume: bool,
    /// Set (e.g. by a Ctrl-C handler) to stop after the current step: a checkpoint is
    /// saved and the run returns [`Outcome::Interrupted`].
    pub stop: Arc<AtomicBool>,
    /// Print nothing (no progress bar, no epoch lines).
    pub quiet: bool,
    /// Called after every optimiser step.
    pub on_step: Option<StepHook<'a>>,
    /// Resume even when the configuration differs from the run's in more than the epoch
    /// count; the change is recorded in the run's `config-changes.txt`.
    pub allow_config_change: bool,
}

impl Default for TrainOptions<'_> {
    fn default() -> Self {
        Self {
            resume: false,
            stop: Arc::new(AtomicBool::new(false)),
            quiet: false,
            on_step: None,
            allow_config_change: false,
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Every configured epoch is done.
    Finished,
    /// Stopped by [`TrainOptions::stop`]; `--resume` continues it.
    Interrupted,
}

/// The result of [`train`].
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The output folder.
    pub out: PathBuf,
    /// Finished or interrupted.
    pub outcome: Outcome,
    /// Where the run stands (history, best validation, steps).
    pub state: RunState,
    /// Wall-clock seconds of this session.
    pub session_seconds: f64,
}

/// The data set and the train / test ids of the configured split.
pub struct SplitData {
    /// The whole data set.
    pub dataset: Dataset,
    /// The split.
    pub split: Split,
    /// The test fold's index in `split`.
    pub test_fold: usize,
    /// Training ids, in split order.
    pub train_ids: Vec<String>,
    /// Test ids.
    pub test_ids: Vec<String>,
}

/// Loads the data set of `cfg` and makes its split.
pub fn load_split(cfg: &TrainConfig) -> Result<SplitData, TrainError> {
    let d = &cfg.data;
    let mut dataset = match d.format {
        Some(f) => Dataset::load_as(&d.path, f)?,
        None => Dataset::load(&d.path)?,
    };
    if dataset.samples.is_empty() {
        return Err(TrainError::file(&d.path, "the data set has no sample"));
    }
    let ids: Vec<String> = dataset.samples.iter().map(|s| s.id.clone()).collect();
    let (split, test_fold) = match d.split {
        SplitKind::Image => (Split::image_wise(&ids, d.folds, d.split_seed)?, d.fold),
        SplitKind::Object => (
            Split::object_wise(&dataset.samples, d.folds, d.split_seed)?,
            d.fold,
        ),
        SplitKind::Ratio => (Split::ratio(&ids, d.train_fraction, Some(d.split_seed))?, 1),
        SplitKind::ImageSets => {
            let trainval = mtgrasp_data::vmrd::read_image_set(&d.path, "trainval")?;
            let test = mtgrasp_data::vmrd::read_image_set(&d.path, "test")?;
            (Split::from_image_sets(trainval, test)?, 1)
        }
    };
    let mut train_ids = split.train_ids(test_fold)?;
    let test_ids = split.test_ids(test_fold)?.to_vec();
    for id in train_ids.iter().chain(&test_ids) {
        if dataset.sample(id).is_none() {
            return Err(TrainError::file(
                &d.path,
                format!("the split names image {id:?}, which the data set does not have"),
            ));
        }
    }
    for extra in &d.extra_train {
        add_training_set(&mut dataset, &mut train_ids, extra)?;
    }
    Ok(SplitData {
        dataset,
        split,
        test_fold,
        train_ids,
        test_ids,
    })
}

/// Adds the images of the data set at `path` (its `trainval` image set when it has one,
/// else all) to `dataset` and to the training ids; the layout and classes must be the
/// main set's and no id may repeat.
fn add_training_set(
    dataset: &mut Dataset,
    train_ids: &mut Vec<String>,
    path: &std::path::Path,
) -> Result<(), TrainError> {
    let extra = Dataset::load_as(path, dataset.format)?;
    if extra.classes != dataset.classes {
        return Err(TrainError::file(
            path,
            format!(
                "data.extra_train: its {} classes differ from the main data set's {}",
                extra.classes.len(),
                dataset.classes.len()
            ),
        ));
    }
    let has_trainval = mtgrasp_data::vmrd::image_set_names(path)
        .iter()
        .any(|n| n == "trainval");
    let wanted: Option<std::collections::HashSet<String>> = if has_trainval {
        Some(
            mtgrasp_data::vmrd::read_image_set(path, "trainval")?
                .into_iter()
                .collect(),
        )
    } else {
        None
    };
    let known: std::collections::HashSet<String> =
        dataset.samples.iter().map(|s| s.id.clone()).collect();
    let mut added = 0usize;
    for s in extra.samples {
        if wanted.as_ref().is_some_and(|w| !w.contains(&s.id)) {
            continue;
        }
        if known.contains(&s.id) {
            return Err(TrainError::file(
                path,
                format!(
                    "data.extra_train: image {:?} is also in {}",
                    s.id,
                    dataset.root.display()
                ),
            ));
        }
        train_ids.push(s.id.clone());
        dataset.samples.push(s);
        added += 1;
    }
    if added == 0 {
        return Err(TrainError::file(path, "data.extra_train: no image to add"));
    }
    Ok(())
}

/// Checks that the data set's classes are the network's (multi-task networks).
fn check_classes(model: &ModelConfig, dataset: &Dataset) -> Result<(), TrainError> {
    if model.od_head().is_none() {
        return Ok(());
    }
    let norm = |v: &[String]| {
        v.iter()
            .map(|c| c.trim().to_lowercase())
            .collect::<Vec<_>>()
    };
    if norm(&model.classes) != norm(&dataset.classes) {
        return Err(TrainError::Run(format!(
            "the data set's {} classes differ from the model's {} (model.classes must list the \
             data set's classes in its order)",
            dataset.classes.len(),
            model.classes.len()
        )));
    }
    Ok(())
}

fn pick(dataset: &Dataset, ids: &[String]) -> Vec<Sample> {
    ids.iter()
        .filter_map(|id| dataset.sample(id).cloned())
        .collect()
}

/// The loss terms the model has, in logging order, total first.
fn logged_terms(model: &ModelConfig, v: &LossValues) -> Vec<(String, f64)> {
    let od = model.od_head().is_some();
    let gd_class = model.gd_has_class();
    let mut out = vec![("total".to_string(), f64::from(v.total))];
    for (name, value) in v.named() {
        let keep = match name {
            "total" => false,
            "gd_class" => gd_class,
            n if n.starts_with("od_") => od,
            _ => true,
        };
        if keep {
            out.push((name.to_string(), f64::from(value)));
        }
    }
    out
}

/// Everything the loop carries between steps.
struct Run<'a> {
    cfg: &'a TrainConfig,
    out: PathBuf,
    device: Device,
    net: MultiTaskNet,
    optim: ModuleOptimizer,
    state: RunState,
    dataset: &'a Dataset,
    test: SampleSet,
    quiet: bool,
}

impl Run<'_> {
    fn save_last(&self) -> Result<(), TrainError> {
        save_checkpoint(
            &checkpoint_dir(&self.out, "last"),
            &self.net,
            Some(&self.optim),
            &self.state,
        )
    }

    fn validate(&self) -> Result<Vec<(String, f64)>, TrainError> {
        let post = validation_postprocess(&self.cfg.model, &self.cfg.postprocess);
        let predictor = Predictor::new(&self.net, self.device.clone().without_autodiff(), post);
        let records = predict_set(&predictor, &self.test)?;
        score(
            &self.cfg.model,
            self.dataset,
            &records,
            &self.state.test_ids,
            &self.cfg.validation,
        )
    }

    fn write_logs(&self) -> Result<(), TrainError> {
        write_metrics_csv(&self.out.join("metrics.csv"), &self.state.history)?;
        write_curves(&self.out.join("curves.png"), &self.state.history)?;
        Ok(())
    }

    fn say(&self, line: &str) {
        if !self.quiet {
            eprintln!("{line}");
        }
    }
}

fn progress_bar(quiet: bool, show: bool, len: usize, epoch: u32, epochs: u32) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(
        Some(len as u64),
        if quiet || !show {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    if let Ok(style) =
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} batches  {msg}  ETA {eta}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_prefix(format!("epoch {}/{epochs}", epoch + 1));
    pb
}

/// Refuses to start a new run over an existing one, or to resume nothing.
fn check_output(out: &Path, resume: bool) -> Result<(), TrainError> {
    mtgrasp_data::atomic::check_output_folder(out, "the output (train.out, --out)")?;
    let has_run = crate::checkpoint_dir::existing(&checkpoint_dir(out, "last")).is_some();
    if resume && !has_run {
        return Err(TrainError::file(
            out,
            "nothing to resume: no checkpoints/last in this output folder",
        ));
    }
    if !resume && has_run {
        return Err(TrainError::file(
            out,
            "this output folder already holds a training run (checkpoints/last); pass --resume to \
             continue it, or choose another output folder",
        ));
    }
    Ok(())
}

/// Checks that the run saved in `last_dir` can continue under `cfg`: same optimiser,
/// seed, batch and split (more epochs are allowed).
fn check_resumable(
    saved: &RunState,
    cfg: &TrainConfig,
    data: &SplitData,
    out: &Path,
) -> Result<(), TrainError> {
    let mismatch = |what: &str, a: String, b: String| {
        Err(TrainError::Run(format!(
            "cannot resume {}: the checkpoint was trained with {what} {a}, the config says {b}",
            out.display()
        )))
    };
    if saved.optimizer != cfg.optim.name() {
        return mismatch(
            "optimiser",
            saved.optimizer.clone(),
            cfg.optim.name().into(),
        );
    }
    if saved.seed != cfg.train.seed {
        return mismatch("seed", saved.seed.to_string(), cfg.train.seed.to_string());
    }
    if saved.batch != cfg.train.batch {
        return mismatch(
            "batch",
            saved.batch.to_string(),
            cfg.train.batch.to_string(),
        );
    }
    if saved.train_ids != data.train_ids || saved.test_ids != data.test_ids {
        return Err(TrainError::Run(format!(
            "cannot resume {}: the data split differs from the checkpoint's",
            out.display()
        )));
    }
    Ok(())
}

/// The dotted keys whose values differ between two TOML tables (`a` the run's, `b` the
/// new), each as `key: old -> new`.
fn toml_differences(prefix: &str, a: &toml::Table, b: &toml::Table, out: &mut Vec<String>) {
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    for k in keys {
        let name = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                toml_differences(&name, x, y, out)
            }
            (x, y) if x == y => {}
            (x, y) => {
                let show = |v: Option<&toml::Value>| v.map_or("(none)".into(), |v| v.to_string());
                out.push(format!("{name}: {} -> {}", show(x), show(y)));
            }
        }
    }
}

/// The differences between the run's saved `config.toml` and `cfg`, apart from
/// `train.epochs` (a resume may train longer) and the paths and switches that do not
/// change what is trained (`train.device`, `train.progress`, `train.prefetch`).
fn config_changes(out: &Path, cfg: &TrainConfig) -> Result<Vec<String>, TrainError> {
    let path = out.join("config.toml");
    let bytes = mtgrasp_data::bounded::read_limited(&path, mtgrasp_data::bounded::MAX_TEXT_BYTES)?;
    let parse = |text: &str, what: &Path| -> Result<toml::Table, TrainError> {
        text.parse::<toml::Table>()
            .map_err(|e| TrainError::file(what, format!("not a TOML table: {e}")))
    };
    let saved_text = String::from_utf8_lossy(&bytes);
    // Read through this version's configuration first, so that a setting an older
    // version did not write (a newer field at its default) is not a difference; a file
    // this version cannot read is compared as written.
    let saved = match TrainConfig::from_toml(&saved_text, &path).map(|c| c.to_toml()) {
        Ok(Ok(normalised)) => parse(&normalised, &path)?,
        _ => parse(&saved_text, &path)?,
    };
    let now_text = cfg.to_toml().map_err(|m| TrainError::file(&path, m))?;
    let now = parse(&now_text, &path)?;
    let mut diffs = Vec::new();
    toml_differences("", &saved, &now, &mut diffs);
    let ignored = [
        "train.epochs",
        "train.device",
        "train.progress",
        "train.prefetch",
    ];
    diffs.retain(|d| !ignored.iter().any(|k| d.starts_with(&format!("{k}:"))));
    Ok(diffs)
}

/// The state of a run that has not trained yet.
fn fresh_state(cfg: &TrainConfig, data: &SplitData) -> RunState {
    RunState {
        format: STATE_FORMAT.into(),
        epochs_done: 0,
        batches_done: 0,
        step: 0,
        seed: cfg.train.seed,
        batch: cfg.train.batch,
        optimizer: cfg.optim.name().into(),
        lr: cfg.schedule.lr_at(cfg.optim.lr(), 0),
        progress: EpochProgress::default(),
        history: Vec::new(),
        best: None,
        train_ids: data.train_ids.clone(),
        test_ids: data.test_ids.clone(),
        elapsed_seconds: 0.0,
    }
}

/// The network, optimiser and state to start from: the `last` checkpoint when resuming
/// (after [`check_resumable`]), else the `train.init` weights or a freshly initialised
/// network seeded from the run.
fn start_or_resume(
    cfg: &TrainConfig,
    data: &SplitData,
    device: &Device,
    resume: bool,
) -> Result<(MultiTaskNet, ModuleOptimizer, RunState), TrainError> {
    let out = &cfg.train.out;
    let last_dir = checkpoint_dir(out, "last");
    let fresh_optim = build_optimizer(&cfg.optim);
    if resume {
        let (saved, _) = read_state(&last_dir)?;
        check_resumable(&saved, cfg, data, out)?;
        let r = load_checkpoint(&last_dir, &cfg.model, device, fresh_optim)?;
        Ok((r.net, r.optimizer, r.state))
    } else {
        device.seed(derive_seed(Stream::Init, cfg.train.seed, 0, 0));
        let net = match &cfg.train.init {
            Some(path) => MultiTaskNet::load_expecting(path, &cfg.model, device)?,
            None => MultiTaskNet::new(&cfg.model, device)?,
        };
        // Ids from the parameters' places, not burn's random draw: the optimiser state is
        // keyed by them, so identical runs write identical checkpoints.
        let net = crate::param_ids::ParamIds::stable(&net)
            .apply(net)
            .map_err(TrainError::Run)?;
        Ok((net, fresh_optim, fresh_state(cfg, data)))
    }
}

/// Appends an accepted configuration change to the run's `config-changes.txt`.
fn record_config_changes(out: &Path, changes: &[String]) -> Result<(), TrainError> {
    let path = out.join("config-changes.txt");
    let mut text = if path.is_file() {
        String::from_utf8_lossy(&mtgrasp_data::bounded::read_limited(
            &path,
            mtgrasp_data::bounded::MAX_TEXT_BYTES,
        )?)
        .into_owned()
    } else {
        String::new()
    };
    let when = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    text.push_str(&format!(
        "# resumed with --allow-config-change at unix time {when}\n{}\n",
        changes.join("\n")
    ));
    mtgrasp_data::atomic::write_atomic_bytes(&path, text.as_bytes())?;
    Ok(())
}

/// Writes the configuration in use and the split beside the checkpoints (every session
/// writes them).
fn write_run_files(cfg: &TrainConfig, data: &SplitData) -> Result<(), TrainError> {
    let out = &cfg.train.out;
    let text = cfg
        .to_toml()
        .map_err(|m| TrainError::file(&out.join("config.toml"), m))?;
    mtgrasp_data::atomic::write_atomic_bytes(&out.join("config.toml"), text.as_bytes())?;
    data.split.write(
        &out.join("split.tsv"),
        &format!(
            "mtgrasp split: {}, test fold {} of {}, seed {}",
            cfg.data.split.name(),
            data.test_fold,
            data.split.k(),
            cfg.data.split_seed
        ),
    )?;
    Ok(())
}

/// What one optimiser step reports to the loop.
enum StepEnd {
    /// Go on with the next batch.
    Continue,
    /// [`TrainOptions::stop`] was set: stop after this step.
    Stop,
}

impl Run<'_> {
    /// Prints what the run is about to do: sizes, split, schedule, Cornell's trivial
    /// baselines, where a resume continues.
    fn announce(&self, data: &SplitData, resume: bool) {
        let cfg = self.cfg;
        if self.state.epochs_done >= cfg.train.epochs {
            self.say(&format!(
                "{}: already trained {} of {} epochs; nothing to do (raise train.epochs to continue)",
                self.out.display(),
                self.state.epochs_done,
                cfg.train.epochs
            ));
            return;
        }
        self.say(&format!(
            "training {} images, validating on {} ({}-wise split, test fold {}), {} epochs, batch {}, {} lr {:e}, output {}",
            data.train_ids.len(),
            data.test_ids.len(),
            cfg.data.split.name(),
            data.test_fold,
            cfg.train.epochs,
            cfg.train.batch,
            cfg.optim.name(),
            cfg.optim.lr(),
            self.out.display()
        ));
        if cfg.model.od_head().is_none() {
            let score = |p| {
                crate::baseline::evaluate_baseline(
                    &data.dataset,
                    &data.train_ids,
                    &data.test_ids,
                    p,
                )
                .map(|r| format!("{:.1}%", 100.0 * r.accuracy))
                .unwrap_or_else(|e| format!("n/a ({e})"))
            };
            self.say(&format!(
                "trivial baselines on this test fold (the mean training rectangle): at the image centre {}, at the mean training centre {}",
                score(crate::baseline::Placement::ImageCentre),
                score(crate::baseline::Placement::MeanCentre)
            ));
        }
        if resume {
            // The run's own numbers, from its checkpoint: where it stopped and the
            // learning rate its schedule had reached (the line above gives the base rate).
            self.say(&format!(
                "resuming the run after epoch {} of {} (+{} batches), step {}, learning rate now {:e}, {:.0} s trained so far",
                self.state.epochs_done,
                cfg.train.epochs,
                self.state.batches_done,
                self.state.step,
                self.state.lr,
                self.state.elapsed_seconds
            ));
        }
    }

    /// One optimiser step on a prepared batch at learning rate `lr`; returns the batch's
    /// loss values. A non-finite loss stops the run with the batch's images named.
    fn step(
        &mut self,
        batch: crate::pipeline::Batch,
        epoch: u32,
        lr: f64,
    ) -> Result<LossValues, TrainError> {
        let cfg = self.cfg;
        let ids: Vec<String> = batch.items.iter().map(|p| p.id.clone()).collect();
        let (inputs, labels): (Vec<Vec<f32>>, Vec<_>) =
            batch.items.into_iter().map(|p| (p.input, p.labels)).unzip();
        let x = stack_inputs(&inputs, &cfg.model, &self.device)?;
        let targets = build_targets(&labels, &cfg.model, &self.device)?;
        let outputs = self.net.forward(x)?;
        let terms = loss(&outputs, &targets, &cfg.loss)?;
        if !terms.values.total.is_finite() {
            return Err(TrainError::Run(format!(
                "the loss is {} at epoch {}, batch {} (images {}): training diverged; lower \
                 optim.lr or set optim.clip_norm",
                terms.values.total,
                epoch + 1,
                batch.index,
                ids.join(", ")
            )));
        }
        let grads = GradientsParams::from_grads(terms.total.backward(), &self.net);
        self.net = self.optim.step(lr, self.net.clone(), grads);
        self.state.step += 1;
        self.state.batches_done = batch.index + 1;
        Ok(terms.values)
    }

    /// Validates (when the schedule says so), records the epoch in the history, keeps
    /// the best checkpoint, saves `last`, rewrites the logs and prints the epoch's line.
    fn finish_epoch(
        &mut self,
        epoch: u32,
        lr: f64,
        clock: &mut SessionClock,
    ) -> Result<(), TrainError> {
        let cfg = self.cfg;
        let metric = primary_metric(&cfg.model);
        let done = epoch + 1;
        let every = cfg.train.validate_every;
        let validation_start = Instant::now();
        let validation = if every > 0 && (done.is_multiple_of(every) || done == cfg.train.epochs) {
            self.validate()?
        } else {
            Vec::new()
        };
        let validation_seconds = validation_start.elapsed().as_secs_f64();
        let progress = std::mem::take(&mut self.state.progress);
        let record = EpochRecord {
            epoch: done,
            step: self.state.step,
            lr,
            images: progress.images,
            losses: progress.means(),
            validation,
            seconds: progress.seconds + validation_seconds,
        };
        self.state.epochs_done = done;
        self.state.batches_done = 0;
        self.state.lr = cfg.schedule.lr_at(cfg.optim.lr(), done);
        let value = record.metric(metric);
        let improved = match (value, &self.state.best) {
            (Some(v), Some(b)) => v > b.value,
            (Some(_), None) => true,
            (None, _) => false,
        };
        let line = format!(
            "epoch {done}/{}  loss {:.4}  lr {lr:e}  {}{:.1} s",
            cfg.train.epochs,
            record.loss("total").unwrap_or(f64::NAN),
            value.map_or(String::new(), |v| format!(
                "{metric} {:.1}%{}  ",
                100.0 * v,
                if improved { " (best)" } else { "" }
            )),
            record.seconds
        );
        self.state.history.push(record);
        if improved && let Some(v) = value {
            self.state.best = Some(Best {
                metric: metric.into(),
                value: v,
                epoch: done,
            });
        }
        clock.bank(&mut self.state);
        if improved {
            save_checkpoint(
                &checkpoint_dir(&self.out, "best"),
                &self.net,
                None,
                &self.state,
            )?;
        }
        self.save_last()?;
        self.write_logs()?;
        self.say(&line);
        Ok(())
    }
}

/// Adds the wall-clock time of this session to [`RunState::elapsed_seconds`] in pieces,
/// each time the state is about to be saved.
struct SessionClock(Instant);

impl SessionClock {
    fn bank(&mut self, state: &mut RunState) {
        state.elapsed_seconds += self.0.elapsed().as_secs_f64();
        self.0 = Instant::now();
    }
}

/// Trains the network of `cfg` (read from `config_path`, named in messages). Writes into
/// `cfg.train.out`: `config.toml`, `split.tsv`, `checkpoints/{last,best}`, `metrics.csv`,
/// `curves.png`.
///
/// Stages: check the output folder, load the data and its split ([`load_split`]), start a
/// new network or resume the `last` checkpoint and write the run's files, then per epoch:
/// the optimiser steps (with Ctrl-C and `checkpoint_every_steps` checkpoints), validation,
/// logs and checkpoints; last the run's summary.
///
/// A new run refuses an output folder that already holds one (resume it, or choose
/// another folder); a resumed run must have the same model, optimiser, seed, batch and
/// split as the checkpoint (more epochs are allowed).
pub fn train(
    cfg: &TrainConfig,
    config_path: &Path,
    mut opts: TrainOptions<'_>,
) -> Result<RunSummary, TrainError> {
    let session = Instant::now();
    let data = prepare(cfg, config_path, &opts)?;
    let (mut run, train_set) = Run::start(cfg, &data, &opts)?;
    let maker = BatchMaker {
        set: &train_set,
        model: &cfg.model,
        augment: &cfg.augment,
        seed: cfg.train.seed,
    };
    let n_batches = train_set.len().div_ceil(cfg.train.batch);
    let mut outcome = Outcome::Finished;
    let mut clock = SessionClock(Instant::now());
    while run.state.epochs_done < cfg.train.epochs {
        let (epoch, lr, end) = run.train_epoch(&maker, n_batches, &mut opts, &mut clock)?;
        if let StepEnd::Stop = end {
            run.interrupt(epoch, n_batches)?;
            outcome = Outcome::Interrupted;
            break;
        }
        run.finish_epoch(epoch, lr, &mut clock)?;
    }
    Ok(run.finish(outcome, session))
}

/// The checks before anything is written: the config's paths, the output folder, the
/// data and its split; on resume, the folder tidied and the configuration compared with
/// the run's (refused, or recorded with `allow_config_change`).
fn prepare(
    cfg: &TrainConfig,
    config_path: &Path,
    opts: &TrainOptions<'_>,
) -> Result<SplitData, TrainError> {
    cfg.check_paths(config_path)?;
    let out = &cfg.train.out;
    check_output(out, opts.resume)?;
    let data = load_split(cfg)?;
    check_classes(&cfg.model, &data.dataset)?;
    if data.train_ids.is_empty() || data.test_ids.is_empty() {
        return Err(TrainError::Run(
            "the split leaves no training or no test image".into(),
        ));
    }
    if opts.resume {
        // What a killed session left: temporary folders and files, a stale `.old`.
        crate::checkpoint_dir::tidy(out)?;
    }
    if opts.resume && out.join("config.toml").is_file() {
        let changes = config_changes(out, cfg)?;
        if !changes.is_empty() && !opts.allow_config_change {
            return Err(TrainError::Run(format!(
                "cannot resume {}: the configuration differs from the run's in more than \
                 train.epochs:\n  {}\npass --allow-config-change to resume anyway (recorded \
                 in config-changes.txt), or train into another folder",
                out.display(),
                changes.join("\n  ")
            )));
        }
        if !changes.is_empty() {
            record_config_changes(out, &changes)?;
        }
    }
    Ok(data)
}

impl<'a> Run<'a> {
    /// Starts the run on its device: a new network or the `last` checkpoint resumed, the
    /// run's files written, the training and test images, the run announced. Returns the
    /// run and the training images.
    fn start(
        cfg: &'a TrainConfig,
        data: &'a SplitData,
        opts: &TrainOptions<'_>,
    ) -> Result<(Self, SampleSet), TrainError> {
        let device = device_from_name(&cfg.train.device)?.autodiff();
        mtgrasp_model::gemm_conv::set_training_conv(cfg.train.conv);
        let (net, optim, state) = start_or_resume(cfg, data, &device, opts.resume)?;
        write_run_files(cfg, data)?;
        let train_set =
            SampleSet::new(pick(&data.dataset, &data.train_ids), cfg.train.cache_images);
        let test = SampleSet::new(pick(&data.dataset, &data.test_ids), cfg.train.cache_images);
        let run = Run {
            cfg,
            out: cfg.train.out.clone(),
            device,
            net,
            optim,
            state,
            dataset: &data.dataset,
            test,
            quiet: opts.quiet,
        };
        run.announce(data, opts.resume);
        Ok((run, train_set))
    }

    /// The optimiser steps of the next epoch (from where a resumed run stopped within
    /// it), behind a progress bar, with the step hook, Ctrl-C and the
    /// `checkpoint_every_steps` checkpoints. Returns the epoch, its learning rate and how
    /// the steps ended.
    fn train_epoch(
        &mut self,
        maker: &BatchMaker<'_>,
        n_batches: usize,
        opts: &mut TrainOptions<'_>,
        clock: &mut SessionClock,
    ) -> Result<(u32, f64, StepEnd), TrainError> {
        let cfg = self.cfg;
        let epoch = self.state.epochs_done;
        let lr = cfg.schedule.lr_at(cfg.optim.lr(), epoch);
        self.state.lr = lr;
        let order = epoch_order(cfg.train.seed, epoch, maker.set.len());
        let first = self.state.batches_done;
        let pb = progress_bar(
            opts.quiet,
            cfg.train.progress,
            n_batches,
            epoch,
            cfg.train.epochs,
        );
        pb.set_position(first as u64);
        let epoch_start = Instant::now();
        let seconds_before = self.state.progress.seconds;
        let mut end = StepEnd::Continue;
        maker.run_epoch(
            epoch,
            &order,
            cfg.train.batch,
            first,
            cfg.train.prefetch,
            |b| {
                let t = Instant::now();
                let images = b.items.len();
                let index = b.index;
                let values = self.step(b, epoch, lr)?;
                let logged = logged_terms(&cfg.model, &values);
                self.state.progress.add(&logged, images);
                self.state.progress.seconds = seconds_before + epoch_start.elapsed().as_secs_f64();
                let total = f64::from(values.total);
                let rate = images as f64 / t.elapsed().as_secs_f64().max(1e-9);
                let mean = self
                    .state
                    .progress
                    .means()
                    .first()
                    .map_or(total, |(_, v)| *v);
                pb.set_message(format!(
                    "loss {mean:.4} (batch {total:.4})  {rate:.1} img/s"
                ));
                pb.inc(1);
                if let Some(f) = opts.on_step.as_mut() {
                    f(&StepInfo {
                        epoch,
                        batch: index,
                        step: self.state.step,
                        loss: total,
                    });
                }
                if opts.stop.load(Ordering::SeqCst) {
                    end = StepEnd::Stop;
                    return Ok(false);
                }
                let every = cfg.train.checkpoint_every_steps;
                if every > 0
                    && self.state.step.is_multiple_of(every)
                    && self.state.batches_done < n_batches
                {
                    clock.bank(&mut self.state);
                    self.save_last()?;
                }
                Ok(true)
            },
        )?;
        pb.finish_and_clear();
        clock.bank(&mut self.state);
        Ok((epoch, lr, end))
    }

    /// Stopped from outside within `epoch`: saves `last` and says where the run stopped.
    fn interrupt(&self, epoch: u32, n_batches: usize) -> Result<(), TrainError> {
        self.save_last()?;
        self.say(&format!(
            "interrupted after step {} (epoch {}, batch {}/{}); checkpoint saved in {}",
            self.state.step,
            epoch + 1,
            self.state.batches_done,
            n_batches,
            checkpoint_dir(&self.out, "last").display()
        ));
        Ok(())
    }

    /// The run's summary; a finished run with a best checkpoint says where it is.
    fn finish(self, outcome: Outcome, session: Instant) -> RunSummary {
        if outcome == Outcome::Finished
            && let Some(b) = &self.state.best
        {
            self.say(&format!(
                "done: best {} {:.1}% at epoch {} ({}), {:.0} s in all",
                b.metric,
                100.0 * b.value,
                b.epoch,
                checkpoint_dir(&self.out, "best").display(),
                self.state.elapsed_seconds
            ));
        }
        RunSummary {
            out: self.out,
            outcome,
            state: self.state,
            session_seconds: session.elapsed().as_secs_f64(),
        }
    }
}
