//! The paper's table from trial records: success / trials per task and object count for
//! each perception variant, with the paper's Baxter numbers as a reference row.

use super::{Task, TrialRecord};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write;

/// Trials and successes of one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CellResult {
    /// Trials run.
    pub trials: u32,
    /// Trials that succeeded.
    pub success: u32,
}

/// One perception variant's results over a run (named apart from
/// `mtgrasp_sim::SynthSummary`, what a data-set run reports).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct VariantSummary {
    /// `task -> object count -> cell`.
    pub cells: BTreeMap<Task, BTreeMap<u32, CellResult>>,
    /// Mean moves per trial.
    pub mean_moves: f64,
    /// Grasps that lifted an object over all grasps executed.
    pub grasp_success: f64,
    /// Mean wall time per trial, seconds.
    pub seconds_per_trial: f64,
    /// Trials.
    pub trials: u32,
}

/// The paper's Baxter success rates, percent, by task and object count (SPEC section 5).
pub fn paper_reference(task: Task, objects: u32) -> Option<f64> {
    match (task, objects) {
        (Task::Cs, 3) => Some(86.7),
        (Task::Cs, 4) => Some(85.0),
        (Task::Cs, 5) => Some(86.7),
        (Task::Ss, 2) => Some(80.0),
        (Task::Ss, 3) => Some(60.0),
        (Task::Ss, 4) => Some(55.0),
        (Task::Is, 3) => Some(60.0),
        (Task::Is, 4) => Some(40.0),
        (Task::Is, 5) => Some(28.0),
        _ => None,
    }
}

/// The summary of one variant's records.
pub fn summarise(records: &[TrialRecord]) -> VariantSummary {
    let mut s = VariantSummary::default();
    let (mut moves, mut grasps, mut lifts, mut secs) = (0u64, 0u64, 0u64, 0.0f64);
    for r in records {
        let c = s
            .cells
            .entry(r.task)
            .or_default()
            .entry(r.objects)
            .or_default();
        c.trials += 1;
        c.success += u32::from(r.success);
        moves += u64::from(r.moves);
        grasps += u64::from(r.grasps);
        lifts += u64::from(r.lifts);
        secs += r.seconds;
        s.trials += 1;
    }
    let n = f64::from(s.trials.max(1));
    s.mean_moves = moves as f64 / n;
    s.grasp_success = if grasps > 0 {
        lifts as f64 / grasps as f64
    } else {
        0.0
    };
    s.seconds_per_trial = secs / n;
    s
}

/// The table as text: one column per `(task, objects)` cell, one row per variant, then the
/// paper's row; moves, grasp success and time per variant below.
pub fn table_text(variants: &[(String, VariantSummary)]) -> String {
    let mut cols: Vec<(Task, u32)> = Vec::new();
    for (_, s) in variants {
        for (t, m) in &s.cells {
            for n in m.keys() {
                if !cols.contains(&(*t, *n)) {
                    cols.push((*t, *n));
                }
            }
        }
    }
    cols.sort();
    let mut out = String::new();
    let head: Vec<String> = cols
        .iter()
        .map(|(t, n)| format!("{} {n}", t.name().to_uppercase()))
        .collect();
    let _ = writeln!(out, "| variant | {} |", head.join(" | "));
    let _ = writeln!(out, "|---|{}", "---|".repeat(cols.len()));
    for (name, s) in variants {
        let cells: Vec<String> = cols
            .iter()
            .map(|(t, n)| match s.cells.get(t).and_then(|m| m.get(n)) {
                Some(c) => format!(
                    "{}/{} ({:.0} %)",
                    c.success,
                    c.trials,
                    100.0 * f64::from(c.success) / f64::from(c.trials.max(1))
                ),
                None => "-".into(),
            })
            .collect();
        let _ = writeln!(out, "| {name} | {} |", cells.join(" | "));
    }
    let paper: Vec<String> = cols
        .iter()
        .map(|(t, n)| paper_reference(*t, *n).map_or("-".into(), |p| format!("{p:.1} %")))
        .collect();
    let _ = writeln!(out, "| paper (Baxter) | {} |", paper.join(" | "));
    out.push('\n');
    for (name, s) in variants {
        let _ = writeln!(
            out,
            "{name}: {} trials, {:.2} moves per trial, grasp success {:.1} % of attempts, {:.2} s per trial",
            s.trials,
            s.mean_moves,
            100.0 * s.grasp_success,
            s.seconds_per_trial
        );
    }
    out
}
