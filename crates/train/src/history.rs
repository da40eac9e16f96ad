//! The per-epoch record of a run and its `metrics.csv`.

use mtgrasp_data::DataError;
use mtgrasp_data::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What one finished epoch measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epochs finished (1 for the first).
    pub epoch: u32,
    /// Optimiser steps taken since the start of the run, at the end of this epoch.
    pub step: u64,
    /// Learning rate used during the epoch.
    pub lr: f64,
    /// Training images seen in the epoch.
    pub images: usize,
    /// Mean over the epoch's batches of each loss term, `("total", ..)` first, in the
    /// model's order.
    pub losses: Vec<(String, f64)>,
    /// Validation metrics on the split's test fold (e.g. `("cornell_accuracy", 0.83)`),
    /// the deciding one first; empty when this epoch was not validated.
    pub validation: Vec<(String, f64)>,
    /// Wall-clock seconds of the epoch (training plus validation).
    pub seconds: f64,
}

impl EpochRecord {
    /// The value of loss term `name`.
    pub fn loss(&self, name: &str) -> Option<f64> {
        self.losses.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    /// The value of validation metric `name`.
    pub fn metric(&self, name: &str) -> Option<f64> {
        self.validation
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
    }
}

/// Names in order of first appearance over `rows`, taken from `pick` (the loss terms or
/// the validation metrics): the CSV's columns and the curves' series.
pub(crate) fn column_names<'a>(
    rows: &'a [EpochRecord],
    pick: impl Fn(&'a EpochRecord) -> &'a [(String, f64)],
) -> Vec<&'a str> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        for (n, _) in pick(r) {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    names
}

/// Formats a float for the CSV: shortest round-trip form, empty for a missing value.
fn cell(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v}"),
        Some(v) => format!("{v}").to_lowercase(),
        None => String::new(),
    }
}

/// The CSV text: header `epoch,step,lr,images,loss_<term>...,val_<metric>...,seconds`, one
/// row per epoch; a metric an epoch did not measure is an empty cell.
pub fn metrics_csv(rows: &[EpochRecord]) -> String {
    let losses = column_names(rows, |r| &r.losses);
    let metrics = column_names(rows, |r| &r.validation);
    let mut out = String::from("epoch,step,lr,images");
    for n in &losses {
        out.push_str(&format!(",loss_{n}"));
    }
    for n in &metrics {
        out.push_str(&format!(",val_{n}"));
    }
    out.push_str(",seconds\n");
    for r in rows {
        out.push_str(&format!("{},{},{},{}", r.epoch, r.step, r.lr, r.images));
        for n in &losses {
            out.push(',');
            out.push_str(&cell(r.loss(n)));
        }
        for n in &metrics {
            out.push(',');
            out.push_str(&cell(r.metric(n)));
        }
        out.push_str(&format!(",{:.3}\n", r.seconds));
    }
    out
}

/// Rewrites `path` (atomically) with [`metrics_csv`] of `rows`.
pub fn write_metrics_csv(path: &Path, rows: &[EpochRecord]) -> Result<(), DataError> {
    let text = metrics_csv(rows);
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(epoch: u32, val: Option<f64>) -> EpochRecord {
        EpochRecord {
            epoch,
            step: u64::from(epoch) * 10,
            lr: 1e-3,
            images: 20,
            losses: vec![("total".into(), 2.5), ("box".into(), 0.5)],
            validation: val
                .map(|v| vec![("cornell_accuracy".to_string(), v)])
                .unwrap_or_default(),
            seconds: 1.25,
        }
    }

    #[test]
    fn csv_has_one_column_per_term_and_blank_missing_metrics() {
        let csv = metrics_csv(&[row(1, None), row(2, Some(0.75))]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "epoch,step,lr,images,loss_total,loss_box,val_cornell_accuracy,seconds"
        );
        assert_eq!(lines[1], "1,10,0.001,20,2.5,0.5,,1.250");
        assert_eq!(lines[2], "2,20,0.001,20,2.5,0.5,0.75,1.250");
    }

    #[test]
    fn written_file_matches_text() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.csv");
        let rows = [row(1, Some(0.5))];
        write_metrics_csv(&p, &rows).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), metrics_csv(&rows));
    }
}
