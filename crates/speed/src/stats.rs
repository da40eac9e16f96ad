//! Timing: median / min / max of runs, and several paths timed taking turns.

use std::time::{Duration, Instant};

/// Median, min and max of some runs, milliseconds.
#[derive(Debug, Clone, Copy)]
pub struct Stats {
    /// Median.
    pub median: f64,
    /// Fastest.
    pub min: f64,
    /// Slowest.
    pub max: f64,
}

impl Stats {
    /// The statistics of `times` (NaN without any).
    pub fn of(times: &[Duration]) -> Self {
        let mut ms: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        let n = ms.len();
        let median = if n == 0 {
            f64::NAN
        } else if n % 2 == 1 {
            ms[n / 2]
        } else {
            (ms[n / 2 - 1] + ms[n / 2]) / 2.0
        };
        Self {
            median,
            min: ms.first().copied().unwrap_or(f64::NAN),
            max: ms.last().copied().unwrap_or(f64::NAN),
        }
    }

    /// Reads `{"median", "min", "max"}` (the PyTorch twin's report).
    pub fn from_json(v: &serde_json::Value) -> Option<Self> {
        Some(Self {
            median: v.get("median")?.as_f64()?,
            min: v.get("min")?.as_f64()?,
            max: v.get("max")?.as_f64()?,
        })
    }
}

/// A path of [`time_in_turn`]: one call of the measured work, which returns the time it
/// measured itself (the PyTorch twin, whose pipe is not part of its time) or `None` to be
/// timed from outside.
pub type TimedPath<'a> = Box<dyn FnMut() -> anyhow::Result<Option<Duration>> + 'a>;

/// Times several paths taking turns: every run times each path once, in order, so a slow
/// phase of a shared machine falls on all of them alike. A path that fails is not run
/// again and reports its error. Each turn starts with one untimed call: ONNX Runtime's
/// worker threads spin for a while after a run, and on two cores the path timed right
/// after it lost up to 40 % to that spinning (the demo network at batch 4); a pause
/// instead of the extra call would time every path cold (ONNX Runtime three times slower
/// on the demo network), not as a robot's loop runs it.
pub fn time_in_turn(
    warmup: usize,
    runs: usize,
    paths: &mut [TimedPath<'_>],
) -> Vec<anyhow::Result<Stats>> {
    let mut times: Vec<anyhow::Result<Vec<Duration>>> =
        paths.iter().map(|_| Ok(Vec::with_capacity(runs))).collect();
    for i in 0..warmup + runs {
        for (f, t) in paths.iter_mut().zip(&mut times) {
            let Ok(v) = t else { continue };
            if let Err(e) = f() {
                *t = Err(e);
                continue;
            }
            let start = Instant::now();
            match f() {
                Ok(own) if i >= warmup => v.push(own.unwrap_or_else(|| start.elapsed())),
                Ok(_) => {}
                Err(e) => *t = Err(e),
            }
        }
    }
    times
        .into_iter()
        .map(|t| t.map(|v| Stats::of(&v)))
        .collect()
}

/// The stats of the next path timed in [`time_in_turn`] if `path` was set up and timed,
/// else why it was not.
pub fn next_stats<T>(
    stats: &mut impl Iterator<Item = anyhow::Result<Stats>>,
    path: &Result<T, String>,
    what: &str,
) -> Result<Stats, String> {
    match path {
        Ok(_) => stats
            .next()
            .unwrap_or_else(|| panic!("{what}'s path"))
            .map_err(|e| e.to_string()),
        Err(e) => Err(e.clone()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_take_turns_and_a_failing_one_keeps_its_error() {
        let order = std::cell::RefCell::new(Vec::new());
        let mut calls_b = 0;
        let mut paths: Vec<TimedPath<'_>> = vec![
            Box::new(|| {
                order.borrow_mut().push('a');
                Ok(None)
            }),
            Box::new(|| {
                order.borrow_mut().push('b');
                calls_b += 1;
                anyhow::ensure!(calls_b < 3, "b broke");
                Ok(None)
            }),
        ];
        let stats = time_in_turn(1, 3, &mut paths);
        drop(paths);
        // one warm-up and three runs, each turn an untimed call and a timed one: b fails
        // at its third call and is not run again
        let order: String = order.into_inner().into_iter().collect();
        assert_eq!(order, "aabbaabaaaa");
        assert_eq!(stats.len(), 2);
        assert!(stats[0].is_ok());
        assert!(
            stats[1]
                .as_ref()
                .unwrap_err()
                .to_string()
                .contains("b broke")
        );
    }

    #[test]
    fn a_path_that_times_itself_is_given_its_own_time() {
        let mut paths: Vec<TimedPath<'_>> = vec![Box::new(|| {
            std::thread::sleep(Duration::from_millis(2));
            Ok(Some(Duration::from_micros(700)))
        })];
        let s = time_in_turn(1, 3, &mut paths).pop().unwrap().unwrap();
        assert_eq!((s.median, s.min, s.max), (0.7, 0.7, 0.7));
    }

    #[test]
    fn stats_median_of_even_and_odd_counts() {
        let d = |ms: u64| Duration::from_millis(ms);
        let s = Stats::of(&[d(3), d(1), d(2)]);
        assert_eq!((s.median, s.min, s.max), (2.0, 1.0, 3.0));
        assert_eq!(Stats::of(&[d(1), d(2), d(3), d(10)]).median, 2.5);
    }
}
