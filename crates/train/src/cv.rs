//! Cross-validation summaries: per-fold results, their mean and spread, as a table or JSON.

use crate::TrainError;
use crate::baseline::{Placement, evaluate_baseline};
use crate::config::{SplitKind, TrainConfig};
use crate::trainer::{Outcome, TrainOptions, load_split, train};
use crate::validate::primary_metric;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The outcome of one fold of `train-cv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldResult {
    /// Fold index (0-based): the fold held out for testing.
    pub fold: usize,
    /// Training images.
    pub train_images: usize,
    /// Test images.
    pub test_images: usize,
    /// The validation metric (Cornell accuracy or mAPg, as a fraction) of the final
    /// network on the held-out fold: the fold's result, with no model selection on the
    /// test images.
    pub metric: f64,
    /// The best validation metric over the epochs (optimistic: chosen on the test fold).
    pub best: f64,
    /// The epoch that scored [`FoldResult::best`].
    pub best_epoch: u32,
    /// The same metric for the trivial baseline (mean training rectangle at the image
    /// centre), when it applies (Cornell).
    pub baseline: Option<f64>,
    /// Wall-clock seconds of the fold.
    pub seconds: f64,
    /// The fold's output folder.
    pub out_dir: String,
}

/// Mean and spread of a list of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divides by `n - 1`; 0 for a single value).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values`; `None` when empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some(Self {
            mean,
            std: var.sqrt(),
            min,
            max,
        })
    }
}

/// The whole cross-validation result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvSummary {
    /// Metric name (`cornell_accuracy` or `mapg`).
    pub metric: String,
    /// How the images were split (`image`, `object`).
    pub split: String,
    /// Per-fold results, by fold.
    pub folds: Vec<FoldResult>,
    /// Mean and spread of the folds' final metric.
    pub spread: Option<Spread>,
    /// Mean and spread of the folds' best metric.
    pub best_spread: Option<Spread>,
    /// Mean and spread of the baseline's metric, when every fold has one.
    pub baseline_spread: Option<Spread>,
}

impl CvSummary {
    /// Builds the summary of `folds`.
    pub fn new(metric: &str, split: &str, folds: Vec<FoldResult>) -> Self {
        let values: Vec<f64> = folds.iter().map(|f| f.metric).collect();
        let best: Vec<f64> = folds.iter().map(|f| f.best).collect();
        let base: Option<Vec<f64>> = folds.iter().map(|f| f.baseline).collect();
        Self {
            metric: metric.into(),
            split: split.into(),
            spread: Spread::of(&values),
            best_spread: Spread::of(&best),
            baseline_spread: base.as_deref().and_then(Spread::of),
            folds,
        }
    }

    /// A plain-text table (percentages), one line per fold, then mean and spread.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}-wise {}-fold cross-validation, metric {}",
            self.split,
            self.folds.len(),
            self.metric
        );
        let _ = writeln!(
            s,
            "{:>4}  {:>5}  {:>4}  {:>7}  {:>13}  {:>9}  {:>8}",
            "fold", "train", "test", "final%", "best% (epoch)", "baseline%", "time s"
        );
        for f in &self.folds {
            let base = f
                .baseline
                .map_or_else(|| "-".to_string(), |b| format!("{:.1}", 100.0 * b));
            let _ = writeln!(
                s,
                "{:>4}  {:>5}  {:>4}  {:>7.1}  {:>13}  {:>9}  {:>8.0}",
                f.fold,
                f.train_images,
                f.test_images,
                100.0 * f.metric,
                format!("{:.1} ({})", 100.0 * f.best, f.best_epoch),
                base,
                f.seconds
            );
        }
        if let Some(sp) = &self.spread {
            let _ = writeln!(
                s,
                "final: mean {:.1}%  std {:.1}  (min {:.1}, max {:.1})",
                100.0 * sp.mean,
                100.0 * sp.std,
                100.0 * sp.min,
                100.0 * sp.max
            );
        }
        if let Some(sp) = &self.best_spread {
            let _ = writeln!(
                s,
                "best epoch per fold (chosen on the test fold, optimistic): mean {:.1}%  std {:.1}",
                100.0 * sp.mean,
                100.0 * sp.std
            );
        }
        if let Some(sp) = &self.baseline_spread {
            let _ = writeln!(
                s,
                "baseline (mean training rectangle at the image centre): mean {:.1}%  std {:.1}",
                100.0 * sp.mean,
                100.0 * sp.std
            );
        }
        s
    }
}

/// Options of [`train_cv`].
pub struct CvOptions {
    /// Number of folds.
    pub folds: usize,
    /// Image-wise or object-wise folds.
    pub split: SplitKind,
    /// Resume folds that were interrupted (and skip finished ones).
    pub resume: bool,
    /// Set to stop after the current step (the fold in progress is checkpointed).
    pub stop: Arc<AtomicBool>,
    /// Print nothing.
    pub quiet: bool,
}

/// The result of [`train_cv`]: the summary of the folds done, and whether it stopped early.
pub struct CvRun {
    /// The folds trained so far.
    pub summary: CvSummary,
    /// `true` when [`CvOptions::stop`] ended the run before the last fold.
    pub interrupted: bool,
}

/// The Cornell protocol in one call: trains fold `f` of a k-fold split for every `f`,
/// each in `OUT/fold{f}` (`OUT` = `cfg.train.out`), and scores the best checkpoint of each
/// on its held-out fold, with the trivial baseline beside it (GD-only networks).
pub fn train_cv(
    cfg: &TrainConfig,
    config_path: &Path,
    opts: &CvOptions,
) -> Result<CvRun, TrainError> {
    if !matches!(opts.split, SplitKind::Image | SplitKind::Object) {
        return Err(TrainError::Run(
            "train-cv needs an image-wise or object-wise split".into(),
        ));
    }
    if opts.folds < 2 {
        return Err(TrainError::Run(format!(
            "train-cv needs at least 2 folds, got {}",
            opts.folds
        )));
    }
    if cfg.train.validate_every == 0 {
        return Err(TrainError::Run(
            "train-cv scores every fold: set train.validate_every to at least 1".into(),
        ));
    }
    let metric = primary_metric(&cfg.model);
    let mut results = Vec::with_capacity(opts.folds);
    let mut interrupted = false;
    for fold in 0..opts.folds {
        let mut c = cfg.clone();
        c.data.split = opts.split;
        c.data.folds = opts.folds;
        c.data.fold = fold;
        c.train.out = cfg.train.out.join(format!("fold{fold}"));
        let has_run = crate::checkpoint_dir::existing(&crate::checkpoint::checkpoint_dir(
            &c.train.out,
            "last",
        ))
        .is_some();
        if !opts.quiet {
            eprintln!("== fold {}/{} ==", fold + 1, opts.folds);
        }
        let summary = train(
            &c,
            config_path,
            TrainOptions {
                resume: opts.resume && has_run,
                stop: opts.stop.clone(),
                quiet: opts.quiet,
                on_step: None,
                allow_config_change: false,
            },
        )?;
        if summary.outcome == Outcome::Interrupted {
            interrupted = true;
            break;
        }
        let data = load_split(&c)?;
        let baseline = if cfg.model.od_head().is_none() {
            Some(
                evaluate_baseline(
                    &data.dataset,
                    &data.train_ids,
                    &data.test_ids,
                    Placement::ImageCentre,
                )
                .map_err(TrainError::Run)?
                .accuracy,
            )
        } else {
            None
        };
        let (best, best_epoch) = summary
            .state
            .best
            .as_ref()
            .map_or((0.0, 0), |b| (b.value, b.epoch));
        // The final network's score: the last epoch is always validated.
        let value = summary
            .state
            .history
            .last()
            .and_then(|r| r.metric(metric))
            .unwrap_or(0.0);
        results.push(FoldResult {
            fold,
            train_images: data.train_ids.len(),
            test_images: data.test_ids.len(),
            metric: value,
            best,
            best_epoch,
            baseline,
            seconds: summary.state.elapsed_seconds,
            out_dir: c.train.out.display().to_string(),
        });
    }
    Ok(CvRun {
        summary: CvSummary::new(metric, opts.split.name(), results),
        interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fold(i: usize, m: f64, b: Option<f64>) -> FoldResult {
        FoldResult {
            fold: i,
            train_images: 8,
            test_images: 2,
            metric: m,
            best: (m + 0.1).min(1.0),
            best_epoch: 3,
            baseline: b,
            seconds: 10.0,
            out_dir: format!("out/fold{i}"),
        }
    }

    #[test]
    fn spread_uses_sample_std() {
        let s = Spread::of(&[0.5, 0.7, 0.9]).unwrap();
        assert!((s.mean - 0.7).abs() < 1e-12);
        assert!((s.std - 0.2).abs() < 1e-12);
        assert_eq!((s.min, s.max), (0.5, 0.9));
        assert_eq!(Spread::of(&[0.4]).unwrap().std, 0.0);
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn table_lists_folds_and_mean() {
        let s = CvSummary::new(
            "cornell_accuracy",
            "image",
            vec![fold(0, 0.5, Some(0.1)), fold(1, 1.0, Some(0.3))],
        );
        let t = s.table();
        assert!(t.contains("final: mean 75.0%"), "{t}");
        assert!(t.contains("optimistic): mean 80.0%"), "{t}");
        assert!(t.contains("baseline"), "{t}");
        assert_eq!(t.lines().count(), 7, "{t}");
        let no_base = CvSummary::new(
            "mapg",
            "image",
            vec![fold(0, 0.5, None), fold(1, 0.6, Some(0.1))],
        );
        assert!(no_base.baseline_spread.is_none());
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"folds\""));
    }
}
