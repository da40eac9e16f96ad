//! The predictions file (SPEC section 6): JSON Lines, one record per image.
//!
//! `predict` writes it, `eval` and `plan` read it. Coordinates are 0-based pixels of the
//! input image; corners follow the data sets' convention (`p0 -> p1` is the gripper
//! opening). Readers accept unknown fields and reject malformed records with the line
//! number.

use mtgrasp_data::atomic::write_atomic;
use mtgrasp_geometry::{BBox, GraspRect, Point};
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A problem reading or writing a predictions file.
#[derive(Debug, Error)]
pub enum PredictionsError {
    /// The file could not be read or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A line is not a valid record.
    #[error("{}:{line}: {message}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
}

/// Corners `[[x, y]; 4]` in pixels.
pub type Corners = [[f64; 2]; 4];

/// Corners of a rectangle in file form.
pub fn corners_of(rect: &GraspRect) -> Corners {
    rect.corners().map(|p| [p.x, p.y])
}

/// Corners in file form as geometry points.
pub fn corner_points(c: &Corners) -> [Point; 4] {
    c.map(|[x, y]| Point::new(x, y))
}

/// A grasp in the record's `grasps` list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredGrasp {
    /// Corners, `p0 -> p1` along the opening.
    pub corners: Corners,
    /// Score (graspability, times class probability when classes are predicted).
    pub score: f32,
    /// Class of the grasped object, when predicted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class: Option<String>,
}

/// The grasp paired with an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedGrasp {
    /// Corners, `p0 -> p1` along the opening.
    pub corners: Corners,
    /// The grasp's score.
    pub score: f32,
}

/// An object in the record's `objects` list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredObject {
    /// `[xmin, ymin, xmax, ymax]`, 0-based pixels.
    pub bbox: [f64; 4],
    /// Class name.
    pub class: String,
    /// Detection score.
    pub score: f32,
    /// The paired grasp, or `null`.
    #[serde(default)]
    pub grasp: Option<PairedGrasp>,
    /// Predicted classes of the objects on top (CC).
    #[serde(default)]
    pub children: Vec<String>,
    /// Predicted classes of the objects underneath (FC).
    #[serde(default)]
    pub parents: Vec<String>,
}

impl PredObject {
    /// The box as a geometry type.
    pub fn bbox(&self) -> BBox {
        let [a, b, c, d] = self.bbox;
        BBox::new(a, b, c, d)
    }
}

/// A relation between two objects of the same record: `child` lies on `parent`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredRelation {
    /// Index into `objects` of the object underneath.
    pub parent: usize,
    /// Index into `objects` of the object on top.
    pub child: usize,
    /// Confidence of the relation.
    #[serde(default)]
    pub score: f32,
}

/// One image's predictions.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PredictionRecord {
    /// Sample id as the data set names it.
    pub image: String,
    /// Grasps sorted by score, best first.
    #[serde(default)]
    pub grasps: Vec<PredGrasp>,
    /// Detected objects.
    #[serde(default)]
    pub objects: Vec<PredObject>,
    /// Relations between `objects`.
    #[serde(default)]
    pub relations: Vec<PredRelation>,
}

impl PredictionRecord {
    /// Checks what JSON typing cannot: finite numbers, relation indices in range, grasps
    /// sorted best first.
    pub fn validate(&self) -> Result<(), String> {
        if self.image.trim().is_empty() {
            return Err("empty \"image\"".into());
        }
        let finite = |c: &Corners| c.iter().flatten().all(|v| v.is_finite());
        for (i, g) in self.grasps.iter().enumerate() {
            if !finite(&g.corners) || !g.score.is_finite() {
                return Err(format!("grasps[{i}]: non-finite value"));
            }
        }
        if self.grasps.windows(2).any(|w| w[0].score < w[1].score) {
            return Err("grasps are not sorted by score, best first".into());
        }
        for (i, o) in self.objects.iter().enumerate() {
            if !o.bbox.iter().all(|v| v.is_finite()) || !o.score.is_finite() {
                return Err(format!("objects[{i}]: non-finite value"));
            }
            if let Some(g) = &o.grasp
                && (!finite(&g.corners) || !g.score.is_finite())
            {
                return Err(format!("objects[{i}].grasp: non-finite value"));
            }
        }
        let n = self.objects.len();
        for (i, r) in self.relations.iter().enumerate() {
            if r.parent >= n || r.child >= n {
                return Err(format!(
                    "relations[{i}]: index out of range ({} objects)",
                    n
                ));
            }
            if r.parent == r.child {
                return Err(format!("relations[{i}]: an object cannot lie on itself"));
            }
        }
        Ok(())
    }
}

/// Largest predictions file read, bytes.
pub const MAX_PREDICTIONS_BYTES: u64 = 1 << 30;

/// Reads a predictions file. Blank lines are skipped; any other line must be a valid
/// record. Duplicate image ids are an error (a record per image).
pub fn read_predictions(path: &Path) -> Result<Vec<PredictionRecord>, PredictionsError> {
    let io = |e: std::io::Error| PredictionsError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file = std::fs::File::open(path).map_err(io)?;
    // A bound on what is read at all, so that a link to an endless stream (or one endless
    // line) cannot take all memory: 1 GiB holds about a million records.
    let limit = MAX_PREDICTIONS_BYTES;
    let mut reader = std::io::BufReader::new(std::io::Read::take(file, limit + 1));
    let records = parse_predictions(&mut reader, path)?;
    if reader.into_inner().limit() == 0 {
        return Err(PredictionsError::Io {
            path: path.to_path_buf(),
            message: format!("larger than the limit of {limit} bytes for a predictions file"),
        });
    }
    Ok(records)
}

/// Parses predictions from any reader; `path` names the source in errors.
pub fn parse_predictions(
    reader: impl BufRead,
    path: &Path,
) -> Result<Vec<PredictionRecord>, PredictionsError> {
    let mut out = Vec::new();
    let mut seen = std::collections::HashMap::new();
    for (i, line) in reader.lines().enumerate() {
        let lineno = i + 1;
        let malformed = |message: String| PredictionsError::Malformed {
            path: path.to_path_buf(),
            line: lineno,
            message,
        };
        let line = line.map_err(|e| malformed(e.to_string()))?;
        if line.trim().is_empty() {
            continue;
        }
        let rec: PredictionRecord =
            serde_json::from_str(&line).map_err(|e| malformed(e.to_string()))?;
        rec.validate().map_err(malformed)?;
        if let Some(prev) = seen.insert(rec.image.clone(), lineno) {
            return Err(malformed(format!(
                "image \"{}\" already had a record on line {prev}",
                rec.image
            )));
        }
        out.push(rec);
    }
    Ok(out)
}

/// Writes a predictions file atomically (temporary file, then rename).
pub fn write_predictions(
    path: &Path,
    records: &[PredictionRecord],
) -> Result<(), PredictionsError> {
    write_atomic(path, |w| {
        for r in records {
            serde_json::to_writer(&mut *w, r)?;
            w.write_all(b"\n")?;
        }
        Ok(())
    })
    .map_err(|e| PredictionsError::Io {
        path: path.to_path_buf(),
        message: e.message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"{"image": "pcd0100",
 "grasps":  [{"corners": [[1,2],[3,4],[5,6],[7,8]], "score": 0.93, "class": "cup"}],
 "objects": [{"bbox": [10, 20, 30, 40], "class": "cup", "score": 0.88,
              "grasp": {"corners": [[1,2],[3,4],[5,6],[7,8]], "score": 0.91},
              "children": ["apple"], "parents": []},
             {"bbox": [12, 22, 32, 42], "class": "apple", "score": 0.5, "grasp": null}],
 "relations": [{"parent": 0, "child": 1, "score": 0.7}], "extra": {"anything": 1}}"#;

    #[test]
    fn reads_the_spec_example_with_unknown_fields() {
        let line = EXAMPLE.replace('\n', " ");
        let recs = parse_predictions(line.as_bytes(), Path::new("p.jsonl")).unwrap();
        assert_eq!(recs.len(), 1);
        assert_eq!(recs[0].objects[0].children, vec!["apple"]);
        assert!(recs[0].objects[1].grasp.is_none());
        assert_eq!(recs[0].relations[0].child, 1);
    }

    #[test]
    fn round_trip_through_a_file() {
        let line = EXAMPLE.replace('\n', " ");
        let recs = parse_predictions(line.as_bytes(), Path::new("p.jsonl")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.jsonl");
        write_predictions(&p, &recs).unwrap();
        assert_eq!(read_predictions(&p).unwrap(), recs);
        write_predictions(&p, &[]).unwrap();
        assert!(read_predictions(&p).unwrap().is_empty());
    }

    #[test]
    fn malformed_lines_name_the_line() {
        let text = "{\"image\": \"a\"}\n\n{\"image\": \"b\", \"grasps\": [{\"corners\": [[1,2]], \"score\": 1}]}\n";
        let err = parse_predictions(text.as_bytes(), Path::new("p.jsonl")).unwrap_err();
        assert!(err.to_string().starts_with("p.jsonl:3:"), "{err}");
        let text =
            "{\"image\": \"a\", \"objects\": [], \"relations\": [{\"parent\": 0, \"child\": 1}]}";
        let err = parse_predictions(text.as_bytes(), Path::new("p.jsonl")).unwrap_err();
        assert!(err.to_string().contains("out of range"), "{err}");
        let text = "{\"image\": \"a\"}\n{\"image\": \"a\"}";
        assert!(
            parse_predictions(text.as_bytes(), Path::new("p"))
                .unwrap_err()
                .to_string()
                .contains("already")
        );
        let text = "not json";
        assert!(parse_predictions(text.as_bytes(), Path::new("p")).is_err());
        assert!(read_predictions(Path::new("/nonexistent/p.jsonl")).is_err());
    }
}
