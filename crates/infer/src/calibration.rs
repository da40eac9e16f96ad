//! The decision thresholds of one network, chosen on validation piles by `mtgrasp
//! calibrate` and kept beside its weights as `calibration.toml`, so that they travel with
//! the weights: [`Predictor::load`](crate::Predictor::load) applies the relation threshold,
//! and the commands that plan with the network (`sim-bench`, `predict`, `serve`, `ros2`)
//! take its object-score gate as their `--min-score` default.
//!
//! Why: the reference rules (a CC class counts above 0.5, relations and plans use
//! detections above 0.5 or Darknet's 0.25) suit a well-trained network; a network whose
//! scores in a stack rarely reach them never lets its relation head change a decision.
//! Both numbers are properties of the trained network, like its weights, so they are
//! measured for it and stored with it.
//!
//! The file:
//! ```toml
//! relation_score_threshold = 0.3   # CC sigmoid score above which a child class counts
//! min_score = 0.15                 # objects above this are planned with (and scored)
//! grasp_min_score = 0.01           # grasps above this (default: min_score)
//!
//! [chosen_on]                      # how (written by mtgrasp calibrate; optional)
//! data = "runs/val"
//! image_set = "test"
//! images = 200
//! criterion = "IA, then OR + OP"
//! or = 0.41
//! op = 0.63
//! ia = 0.30
//! reference_or = 0.15
//! reference_op = 0.72
//! reference_ia = 0.13
//! ```

use crate::InferError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file name beside the weights file.
pub const CALIBRATION_FILE: &str = "calibration.toml";

/// A calibration file larger than this is refused before it is read (a real one is a few
/// hundred bytes).
const MAX_FILE_BYTES: u64 = 64 * 1024;

/// Thresholds chosen for one network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// A children (CC) class counts when its sigmoid score is above this
    /// ([`mtgrasp_scene::PostprocessConfig::relation_score_threshold`]), in `[0, 1]`.
    pub relation_score_threshold: f32,
    /// Objects and grasps scoring above this are what the planner acts on and what the
    /// relation metrics score, in `[0, 1]`: the `--min-score` default of the commands that
    /// plan with this network.
    pub min_score: f32,
    /// Grasps (an object's paired grasp among them) scoring above this are planned with;
    /// `None`: [`Calibration::min_score`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp_min_score: Option<f32>,
    /// How they were chosen (what `mtgrasp calibrate` measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chosen_on: Option<ChosenOn>,
}

/// What a calibration was chosen on and what it scored there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChosenOn {
    /// The validation data set's folder, as given.
    pub data: String,
    /// Its image set scored (`None`: every image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_set: Option<String>,
    /// Images scored.
    pub images: usize,
    /// The rule that picked the pair.
    pub criterion: String,
    /// Relation OR / OP / IA at the chosen pair.
    pub or: f64,
    /// See [`ChosenOn::or`].
    pub op: f64,
    /// See [`ChosenOn::or`].
    pub ia: f64,
    /// Relation OR / OP / IA at the reference rules (0.5 and 0.5).
    pub reference_or: f64,
    /// See [`ChosenOn::reference_or`].
    pub reference_op: f64,
    /// See [`ChosenOn::reference_or`].
    pub reference_ia: f64,
}

impl Calibration {
    /// Checks both thresholds are numbers in `[0, 1]`.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("relation_score_threshold", self.relation_score_threshold),
            ("min_score", self.min_score),
            (
                "grasp_min_score",
                self.grasp_min_score.unwrap_or(self.min_score),
            ),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} must be in [0, 1], got {v}"));
            }
        }
        Ok(())
    }

    /// The gates to plan with: objects above `min_score`, paired grasps above
    /// `grasp_min_score` (default `min_score`).
    pub fn gates(&self) -> mtgrasp_scene::Gates {
        mtgrasp_scene::Gates {
            objects: self.min_score,
            grasps: self.grasp_min_score.unwrap_or(self.min_score),
        }
    }

    /// The calibration file that belongs to `weights` (a `.safetensors` file): the
    /// [`CALIBRATION_FILE`] in its folder.
    pub fn path_for(weights: &Path) -> PathBuf {
        match weights.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.join(CALIBRATION_FILE),
            _ => PathBuf::from(CALIBRATION_FILE),
        }
    }

    /// The calibration beside `weights`, `None` when there is no such file; a file that
    /// is there but cannot be read, is too large, is not valid TOML of this shape or has a
    /// threshold out of range is an error naming it.
    pub fn for_weights(weights: &Path) -> Result<Option<Self>, InferError> {
        let path = Self::path_for(weights);
        match std::fs::metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(InferError::file(&path, e.to_string())),
            Ok(m) if !m.is_file() => Err(InferError::file(&path, "not a file")),
            Ok(_) => Self::read(&path).map(Some),
        }
    }

    /// Reads (at most 64 KiB, through `mtgrasp_data::bounded`) and checks one
    /// calibration file.
    pub fn read(path: &Path) -> Result<Self, InferError> {
        let bytes = mtgrasp_data::bounded::read_limited(path, MAX_FILE_BYTES)?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| InferError::file(path, format!("not UTF-8 text: {e}")))?;
        Self::parse(text).map_err(|e| InferError::file(path, e))
    }

    /// Parses and checks the text of a calibration file.
    pub fn parse(text: &str) -> Result<Self, String> {
        let c: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        c.validate()?;
        Ok(c)
    }

    /// The file's text, with a comment line saying what wrote it.
    pub fn to_toml(&self, header: &str) -> Result<String, String> {
        let body = toml::to_string(self).map_err(|e| e.to_string())?;
        let mut s = String::new();
        for line in header.lines() {
            s.push_str("# ");
            s.push_str(line);
            s.push('\n');
        }
        s.push_str(&body);
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Calibration {
        Calibration {
            relation_score_threshold: 0.3,
            min_score: 0.15,
            grasp_min_score: Some(0.01),
            chosen_on: Some(ChosenOn {
                data: "runs/val".into(),
                image_set: Some("test".into()),
                images: 200,
                criterion: "IA, then OR + OP".into(),
                or: 0.4,
                op: 0.6,
                ia: 0.3,
                reference_or: 0.1,
                reference_op: 0.7,
                reference_ia: 0.1,
            }),
        }
    }

    #[test]
    fn a_written_file_reads_back_the_same() {
        let c = sample();
        let text = c.to_toml("written by a test\nsecond line").unwrap();
        assert!(text.starts_with("# written by a test\n# second line\n"));
        assert_eq!(Calibration::parse(&text).unwrap(), c);
        let bare = Calibration {
            chosen_on: None,
            grasp_min_score: None,
            ..c
        };
        assert_eq!(
            Calibration::parse("relation_score_threshold = 0.3\nmin_score = 0.15\n").unwrap(),
            bare
        );
    }

    #[test]
    fn bad_files_are_errors_naming_what_is_wrong() {
        for (text, says) in [
            (
                "relation_score_threshold = 1.5\nmin_score = 0.1\n",
                "relation_score_threshold must be in [0, 1]",
            ),
            (
                "relation_score_threshold = 0.5\nmin_score = nan\n",
                "min_score must be in [0, 1]",
            ),
            (
                "relation_score_threshold = 0.5\nmin_score = 0.1\ngrasp_min_score = -1\n",
                "grasp_min_score must be in [0, 1]",
            ),
            ("relation_score_threshold = 0.5\n", "min_score"),
            (
                "relation_score_threshold = 0.5\nmin_score = 0.1\nthreshold = 2\n",
                "unknown field",
            ),
            ("relation_score_threshold = [", "TOML"),
        ] {
            let e = Calibration::parse(text).unwrap_err();
            assert!(
                e.contains(says) || (says == "TOML" && !e.is_empty()),
                "{text:?}: {e}"
            );
        }
    }

    #[test]
    fn the_file_beside_the_weights_is_found_or_absent() {
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("model.safetensors");
        assert_eq!(Calibration::for_weights(&weights).unwrap(), None);
        let path = dir.path().join(CALIBRATION_FILE);
        std::fs::write(&path, sample().to_toml("t").unwrap()).unwrap();
        assert_eq!(Calibration::for_weights(&weights).unwrap(), Some(sample()));
        std::fs::write(&path, "min_score = 2\nrelation_score_threshold = 0.5\n").unwrap();
        let e = Calibration::for_weights(&weights).unwrap_err().to_string();
        assert!(
            e.contains(CALIBRATION_FILE) && e.contains("min_score"),
            "{e}"
        );
        std::fs::write(&path, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
        let e = Calibration::for_weights(&weights).unwrap_err().to_string();
        assert!(e.contains("larger than the limit of 65536 bytes"), "{e}");
        assert_eq!(
            Calibration::path_for(Path::new("model.safetensors")),
            PathBuf::from(CALIBRATION_FILE)
        );
    }
}
