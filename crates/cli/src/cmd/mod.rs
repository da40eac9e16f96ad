//! One module per subcommand; each has its clap arguments and a `run` returning the exit
//! code.

pub mod bench;
pub mod bench_profile;
pub mod calibrate;
pub mod data;
pub mod data_show;
pub mod demo;
pub mod eval;
pub mod export;
pub mod plan;
pub mod predict;
pub mod ros2;
pub mod serve;
pub mod sim_bench;
pub mod synth;
pub mod train;

/// Parses a number flag: a number that does not fit (`1e999`) is "too large", not the
/// infinity it would parse to, and `inf` or `nan` are refused by name, so that every
/// range check after this sees a finite number.
fn number<T: std::str::FromStr + Copy + Into<f64>>(
    s: &str,
    kind: &str,
    max: f64,
) -> Result<T, String> {
    let v: T = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    let x: f64 = v.into();
    if x.is_nan() {
        return Err(format!("{s:?} is not a number"));
    }
    if x.is_infinite() {
        let word = s.trim().trim_start_matches(['+', '-']).to_ascii_lowercase();
        return Err(if word.starts_with("inf") {
            "infinity is not accepted: give a finite number".to_string()
        } else {
            format!("{s} is too large (a {kind} holds at most about {max:.1e})")
        });
    }
    Ok(v)
}

/// [`number`] for an `f32` flag.
pub fn number_f32(s: &str) -> Result<f32, String> {
    number(s, "32-bit float", f64::from(f32::MAX))
}

/// [`number`] for an `f64` flag.
pub fn number_f64(s: &str) -> Result<f64, String> {
    number(s, "64-bit float", f64::MAX)
}

/// The weights `--weights` names, or, left out, the file of the built-in `model`, said on
/// stdout (with `why` it was chosen, when there was a choice).
pub fn weights_or_builtin(
    weights: Option<std::path::PathBuf>,
    model: mtgrasp_infer::BuiltinModel,
    why: Option<&str>,
) -> anyhow::Result<std::path::PathBuf> {
    let (file, note) = weights_or_builtin_note(weights, model, why)?;
    if let Some(note) = note {
        println!("{note}");
    }
    Ok(file)
}

/// [`weights_or_builtin`] without printing: the weights, and when the built-in model was
/// chosen, the sentence saying so (for a command whose stdout is its answer, to print on
/// stderr).
pub fn weights_or_builtin_note(
    weights: Option<std::path::PathBuf>,
    model: mtgrasp_infer::BuiltinModel,
    why: Option<&str>,
) -> anyhow::Result<(std::path::PathBuf, Option<String>)> {
    if let Some(w) = weights {
        return Ok((w, None));
    }
    let file = model.weights()?;
    let why = why.map_or(String::new(), |w| format!(", chosen because {w}"));
    let note = format!(
        "no --weights: the built-in model {model} ({}){why}",
        file.display()
    );
    Ok((file, Some(note)))
}

/// Score above which `predict`, `plan` and `draw` show and plan objects and grasps by
/// default: Darknet's detection threshold (`-thresh 0.25`). Evaluation uses everything above
/// 0.01, as the reference does.
pub use mtgrasp_scene::DEFAULT_MIN_SCORE;

/// The post-processing score thresholds of the commands that run a network (`predict`,
/// `serve`): what the network's output keeps before anything is shown or planned.
#[derive(clap::Args)]
pub struct ScoreThresholds {
    /// Keep objects whose score is above this.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = mtgrasp_scene::PostprocessConfig::default().object_score_threshold)]
    pub object_threshold: f32,
    /// Keep grasps whose score is above this.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = mtgrasp_scene::PostprocessConfig::default().grasp_score_threshold)]
    pub grasp_threshold: f32,
}

impl ScoreThresholds {
    /// The default post-processing with these thresholds.
    pub fn postprocess(&self) -> mtgrasp_scene::PostprocessConfig {
        mtgrasp_scene::PostprocessConfig {
            object_score_threshold: self.object_threshold,
            grasp_score_threshold: self.grasp_threshold,
            ..mtgrasp_scene::PostprocessConfig::default()
        }
    }
}

/// Parses an object count flag, `MIN-MAX` or `N`, with `1 <= MIN <= MAX` and, when `max`
/// is given, `MAX <= max` (the one parser of `synth --objects` and `sim-bench --objects`).
pub fn parse_count_range(s: &str, max: Option<u32>) -> Result<(u32, u32), String> {
    let bad = || format!("expected MIN-MAX or N, got {s:?}");
    let (lo, hi): (u32, u32) = match s.split_once('-') {
        Some((a, b)) => (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse().map_err(|_| bad())?;
            (n, n)
        }
    };
    match max {
        Some(m) if lo == 0 || hi < lo || hi > m => {
            Err(format!("object range {s:?}: need 1 <= MIN <= MAX <= {m}"))
        }
        None if lo == 0 || hi < lo => Err(format!("object range {s:?}: need 1 <= MIN <= MAX")),
        _ => Ok((lo, hi)),
    }
}

/// Parses an image size flag `WxH` within `min ..= max` per side (the one parser of
/// `synth --size` and `sim-bench --size`, each with its own bounds).
pub fn parse_image_size(s: &str, min: (u32, u32), max: (u32, u32)) -> Result<(u32, u32), String> {
    let bad = || format!("expected WxH like 320x240, got {s:?}");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(min.0..=max.0).contains(&w) || !(min.1..=max.1).contains(&h) {
        return Err(format!(
            "image size {s:?} out of range ({}x{}..{}x{})",
            min.0, min.1, max.0, max.1
        ));
    }
    Ok((w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_flags_say_too_large_and_refuse_infinity() {
        assert_eq!(number_f32("0.25"), Ok(0.25));
        assert_eq!(number_f64("-3"), Ok(-3.0));
        let e = number_f32("1e999").unwrap_err();
        assert!(e.contains("1e999 is too large"), "{e}");
        let e = number_f32("1e39").unwrap_err();
        assert!(e.contains("too large"), "{e}");
        assert!(number_f64("1e39").is_ok());
        assert!(number_f32("inf").unwrap_err().contains("infinity"));
        assert!(number_f32("-Infinity").unwrap_err().contains("infinity"));
        assert!(number_f32("NaN").unwrap_err().contains("not a number"));
        assert!(number_f32("abc").unwrap_err().contains("not a number"));
    }
}
