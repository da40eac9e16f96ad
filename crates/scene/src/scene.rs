//! The post-processed scene: objects with their paired grasp and relations, all grasps
//! best first; and its conversion to and from a predictions record (SPEC section 6).

use crate::SceneError;
use crate::graph::{DroppedRelation, Relation, RelationGraph};
use crate::predictions::{PairedGrasp, PredGrasp, PredObject, PredRelation, PredictionRecord};
use mtgrasp_geometry::{BBox, GeometryError, GraspRect, Point};
use serde::{Deserialize, Serialize};

/// A grasp rectangle of the scene, kept as its four corners.
///
/// Corners follow the data sets' convention (`p0 -> p1` is the gripper opening), in 0-based
/// pixels of the input image. They are kept as given so that a predictions file read and
/// written again is unchanged; [`SceneGrasp::rect`] rebuilds the 5-D rectangle the way
/// the reference metric does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGrasp {
    /// Corners `[p0, p1, p2, p3]`, pixels.
    pub corners: [Point; 4],
    /// Score: graspability, times the class probability when classes are predicted.
    pub score: f32,
    /// Class name of the grasped object; `None` in GD-only mode (Cornell).
    pub class: Option<String>,
}

impl SceneGrasp {
    /// A grasp from a rectangle.
    pub fn from_rect(rect: &GraspRect, score: f32, class: Option<String>) -> Self {
        Self {
            corners: rect.corners(),
            score,
            class,
        }
    }

    /// The rectangle rebuilt from the corners (centre `(p0 + p2) / 2`, opening `|p1 - p0|`,
    /// jaw `|p2 - p1|`, angle of `p0 -> p1`). Errors only on non-finite corners.
    pub fn rect(&self) -> Result<GraspRect, GeometryError> {
        GraspRect::from_corners(&self.corners)
    }
}

/// A detected object after post-processing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Box, 0-based pixels.
    pub bbox: BBox,
    /// Class name.
    pub class: String,
    /// Detection score (objectness times class probability).
    pub score: f32,
    /// The best same-class grasp overlapping the box enough, or `None`.
    pub grasp: Option<SceneGrasp>,
    /// Predicted classes of the objects on top of this one (CC above the threshold),
    /// strongest first.
    pub children: Vec<String>,
    /// Predicted classes of the objects under this one (FC above the threshold),
    /// strongest first.
    pub parents: Vec<String>,
}

/// Everything one image's detections say, ready for planning, drawing and writing.
///
/// Invariants kept by [`crate::postprocess()`] and [`Scene::from_record`]: `grasps` are
/// sorted best first, `relations` index into `objects` and form no cycle (those dropped to
/// break cycles are in `dropped_relations`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Scene {
    /// Detected objects, best score first.
    pub objects: Vec<SceneObject>,
    /// All kept grasps, best score first (Cornell's prediction is the first).
    pub grasps: Vec<SceneGrasp>,
    /// Relations "child lies on parent" between `objects`, strongest first, acyclic.
    pub relations: Vec<Relation>,
    /// Candidate relations dropped to break cycles, with the cycle each would have closed.
    pub dropped_relations: Vec<DroppedRelation>,
}

impl Scene {
    /// The relation graph of the scene. Relations that would form a cycle (possible only
    /// if `relations` was edited by hand) are dropped and reported by the graph.
    pub fn graph(&self) -> Result<RelationGraph, SceneError> {
        RelationGraph::new(self.objects.len(), self.relations.iter().copied())
    }

    /// Indices of the objects of class `name`, compared lower-cased and trimmed.
    pub fn objects_of_class(&self, name: &str) -> Vec<usize> {
        let key = name.trim().to_lowercase();
        self.objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.class.trim().to_lowercase() == key)
            .map(|(i, _)| i)
            .collect()
    }

    /// The confident part of the scene, what a robot should act on and a picture should
    /// show: objects with score above `min_object_score` (their paired grasp kept when its
    /// score is above `min_paired_grasp_score`), the loose grasps above `min_object_score`,
    /// and the relations (kept and dropped) between kept objects, re-indexed. Order is
    /// kept. The paired grasps have a gate of their own so that a calibrated network plans
    /// with an object's best grasp even when it scores below the objects' gate.
    ///
    /// The predictions file holds every detection above the evaluation thresholds (0.01,
    /// as the reference scores); this is the view for planning and drawing, through
    /// [`crate::ConfidentView`], the one implementation `predict`, `plan` and `draw` share.
    /// Relations are not recomputed (a predictions file does not keep the CC scores they
    /// came from): a relation that a low-score object took from a kept one is lost here.
    ///
    /// Also returns, for each kept object, its index in `self`: the objects of a
    /// post-processed scene are sorted best first, so this is `0..n`; a hand-edited file
    /// may differ.
    pub fn confident(
        &self,
        min_object_score: f32,
        min_paired_grasp_score: f32,
    ) -> (Scene, Vec<usize>) {
        let mut new_index = vec![None; self.objects.len()];
        let mut objects = Vec::new();
        let mut original = Vec::new();
        for (i, o) in self.objects.iter().enumerate() {
            if o.score > min_object_score {
                new_index[i] = Some(objects.len());
                original.push(i);
                let mut o = o.clone();
                o.grasp = o.grasp.filter(|g| g.score > min_paired_grasp_score);
                objects.push(o);
            }
        }
        let remap = |r: &Relation| -> Option<Relation> {
            Some(Relation {
                parent: (*new_index.get(r.parent)?)?,
                child: (*new_index.get(r.child)?)?,
                score: r.score,
            })
        };
        let scene = Scene {
            objects,
            grasps: self
                .grasps
                .iter()
                .filter(|g| g.score > min_object_score)
                .cloned()
                .collect(),
            relations: self.relations.iter().filter_map(remap).collect(),
            dropped_relations: self
                .dropped_relations
                .iter()
                .filter_map(|d| {
                    let cycle: Option<Vec<usize>> =
                        d.cycle.iter().map(|&i| *new_index.get(i)?).collect();
                    Some(DroppedRelation {
                        relation: remap(&d.relation)?,
                        cycle: cycle?,
                    })
                })
                .collect(),
        };
        (scene, original)
    }

    /// The predictions record of this scene for image `image_id`. Grasps are written best
    /// first even if `grasps` was reordered by hand; dropped relations are not part of the
    /// file format and are left out.
    pub fn to_record(&self, image_id: &str) -> PredictionRecord {
        let corners = |c: &[Point; 4]| c.map(|p| [p.x, p.y]);
        let mut grasps: Vec<PredGrasp> = self
            .grasps
            .iter()
            .map(|g| PredGrasp {
                corners: corners(&g.corners),
                score: g.score,
                class: g.class.clone(),
            })
            .collect();
        grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
        PredictionRecord {
            image: image_id.to_string(),
            grasps,
            objects: self
                .objects
                .iter()
                .map(|o| PredObject {
                    bbox: [o.bbox.xmin, o.bbox.ymin, o.bbox.xmax, o.bbox.ymax],
                    class: o.class.clone(),
                    score: o.score,
                    grasp: o.grasp.as_ref().map(|g| PairedGrasp {
                        corners: corners(&g.corners),
                        score: g.score,
                    }),
                    children: o.children.clone(),
                    parents: o.parents.clone(),
                })
                .collect(),
            relations: self
                .relations
                .iter()
                .map(|r| PredRelation {
                    parent: r.parent,
                    child: r.child,
                    score: r.score,
                })
                .collect(),
        }
    }

    /// The scene of a predictions record. The record is validated first (finite numbers,
    /// indices in range, grasps sorted); relations that form a cycle are broken as
    /// [`RelationGraph::new`] does, the dropped ones going to `dropped_relations`. A paired
    /// grasp takes its object's class.
    pub fn from_record(record: &PredictionRecord) -> Result<Self, SceneError> {
        let invalid = |message: String| SceneError::InvalidRecord {
            image: record.image.clone(),
            message,
        };
        record.validate().map_err(invalid)?;
        let points = |c: &[[f64; 2]; 4]| c.map(|[x, y]| Point::new(x, y));
        let objects: Vec<SceneObject> = record
            .objects
            .iter()
            .map(|o| SceneObject {
                bbox: o.bbox(),
                class: o.class.clone(),
                score: o.score,
                grasp: o.grasp.as_ref().map(|g| SceneGrasp {
                    corners: points(&g.corners),
                    score: g.score,
                    class: Some(o.class.clone()),
                }),
                children: o.children.clone(),
                parents: o.parents.clone(),
            })
            .collect();
        let graph = RelationGraph::new(
            objects.len(),
            record.relations.iter().map(|r| Relation {
                parent: r.parent,
                child: r.child,
                score: r.score,
            }),
        )
        .map_err(|e| invalid(e.to_string()))?;
        Ok(Self {
            grasps: record
                .grasps
                .iter()
                .map(|g| SceneGrasp {
                    corners: points(&g.corners),
                    score: g.score,
                    class: g.class.clone(),
                })
                .collect(),
            objects,
            relations: graph.relations().to_vec(),
            dropped_relations: graph.dropped().to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn example_scene() -> Scene {
        let g = SceneGrasp::from_rect(
            &GraspRect::new(50.0, 40.0, 30.0, 10.0, 0.4),
            0.9,
            Some("cup".into()),
        );
        Scene {
            objects: vec![
                SceneObject {
                    bbox: BBox::new(10.0, 10.0, 90.0, 80.0),
                    class: "cup".into(),
                    score: 0.8,
                    grasp: Some(g.clone()),
                    children: vec!["apple".into()],
                    parents: vec![],
                },
                SceneObject {
                    bbox: BBox::new(30.0, 20.0, 60.0, 50.0),
                    class: "apple".into(),
                    score: 0.7,
                    grasp: None,
                    children: vec![],
                    parents: vec!["cup".into()],
                },
            ],
            grasps: vec![
                g,
                SceneGrasp::from_rect(&GraspRect::new(5.0, 5.0, 8.0, 3.0, 1.0), 0.2, None),
            ],
            relations: vec![Relation {
                parent: 0,
                child: 1,
                score: 0.75,
            }],
            dropped_relations: vec![],
        }
    }

    /// With a lower grasp gate, an object keeps a paired grasp scoring between the two
    /// gates, while the loose grasp list stays at the objects' gate.
    #[test]
    fn a_lower_grasp_gate_keeps_weak_paired_grasps_only() {
        let mut s = example_scene();
        if let Some(g) = s.objects[0].grasp.as_mut() {
            g.score = 0.1;
        }
        s.grasps[0].score = 0.1;
        let same = crate::ConfidentView::new(&s, 0.3).unwrap();
        assert!(same.scene.objects[0].grasp.is_none());
        let gated = crate::ConfidentView::with_gates(&s, 0.3, 0.05).unwrap();
        assert_eq!(gated.scene.objects.len(), 2);
        assert_eq!(
            gated.scene.objects[0].grasp.as_ref().map(|g| g.score),
            Some(0.1)
        );
        assert!(gated.scene.grasps.is_empty(), "{:?}", gated.scene.grasps);
        assert!(crate::ConfidentView::with_gates(&s, 0.3, 1.5).is_err());
    }

    #[test]
    fn confident_view_keeps_strong_objects_and_reindexes_relations() {
        let mut s = example_scene();
        // A weak object in front, lying on the apple: indices shift when it goes.
        s.objects.insert(
            0,
            SceneObject {
                bbox: BBox::new(0.0, 0.0, 20.0, 20.0),
                class: "pen".into(),
                score: 0.05,
                grasp: None,
                children: vec![],
                parents: vec!["apple".into()],
            },
        );
        s.relations = vec![
            Relation {
                parent: 1,
                child: 2,
                score: 0.75,
            },
            Relation {
                parent: 2,
                child: 0,
                score: 0.6,
            },
        ];
        s.dropped_relations = vec![
            DroppedRelation {
                relation: Relation {
                    parent: 2,
                    child: 1,
                    score: 0.55,
                },
                cycle: vec![1, 2, 1],
            },
            DroppedRelation {
                relation: Relation {
                    parent: 0,
                    child: 2,
                    score: 0.52,
                },
                cycle: vec![2, 0, 2],
            },
        ];
        let c = s.confident(0.3, 0.5).0;
        assert_eq!(
            c.objects
                .iter()
                .map(|o| o.class.as_str())
                .collect::<Vec<_>>(),
            ["cup", "apple"]
        );
        assert_eq!(
            c.relations,
            [Relation {
                parent: 0,
                child: 1,
                score: 0.75
            }]
        );
        assert_eq!(c.dropped_relations.len(), 1);
        assert_eq!(c.dropped_relations[0].cycle, [0, 1, 0]);
        assert_eq!(c.dropped_relations[0].relation.child, 0);
        assert_eq!(s.confident(0.3, 0.5).1, [1, 2]);
        // The 0.2 grasp goes; the cup keeps its 0.9 grasp, which a higher bar removes.
        assert_eq!(c.grasps.len(), 1);
        assert!(c.objects[0].grasp.is_some());
        assert!(s.confident(0.3, 0.95).0.objects[0].grasp.is_none());
        // Thresholds below every score keep the scene as it is.
        assert_eq!(s.confident(0.0, 0.0).0, s);
        assert!(s.confident(1.0, 1.0).0.objects.is_empty());
    }

    #[test]
    fn round_trip_scene_record_scene() {
        let s = example_scene();
        let rec = s.to_record("00001");
        assert_eq!(rec.image, "00001");
        rec.validate().unwrap();
        let back = Scene::from_record(&rec).unwrap();
        assert_eq!(back, s);
        // ... and through the JSON text of the file format.
        let line = serde_json::to_string(&rec).unwrap();
        let recs = crate::predictions::parse_predictions(line.as_bytes(), Path::new("p")).unwrap();
        // serde_json's default float parsing may be off by an ulp: compare with tolerance.
        let parsed = Scene::from_record(&recs[0]).unwrap();
        assert_eq!(parsed.objects.len(), s.objects.len());
        assert_eq!(parsed.relations, s.relations);
        for (a, b) in parsed.grasps.iter().zip(&s.grasps) {
            assert_eq!((a.score, &a.class), (b.score, &b.class));
            for (p, q) in a.corners.iter().zip(&b.corners) {
                assert!(p.dist(q) < 1e-9);
            }
        }
    }

    #[test]
    fn record_corners_are_kept_exactly() {
        // Hand-labelled, not an exact rectangle: survives record -> scene -> record.
        let line = r#"{"image": "x", "grasps": [{"corners": [[1,2],[9,2.5],[9,7],[1.2,6.8]], "score": 0.5}]}"#;
        let recs = crate::predictions::parse_predictions(line.as_bytes(), Path::new("p")).unwrap();
        let s = Scene::from_record(&recs[0]).unwrap();
        assert_eq!(s.to_record("x"), recs[0]);
        assert!(s.grasps[0].rect().unwrap().width > 7.9);
    }

    #[test]
    fn record_cycles_are_broken_and_reported() {
        let mut rec = example_scene().to_record("a");
        rec.relations.push(PredRelation {
            parent: 1,
            child: 0,
            score: 0.5,
        });
        let s = Scene::from_record(&rec).unwrap();
        assert_eq!(s.relations.len(), 1);
        assert_eq!(s.dropped_relations.len(), 1);
        assert_eq!(s.dropped_relations[0].relation.parent, 1);
        let mut bad = rec.clone();
        bad.relations[0].child = 7;
        assert!(matches!(
            Scene::from_record(&bad),
            Err(SceneError::InvalidRecord { .. })
        ));
    }

    #[test]
    fn class_lookup_ignores_case_and_spaces() {
        let s = example_scene();
        assert_eq!(s.objects_of_class(" Cup"), vec![0]);
        assert!(s.objects_of_class("knife").is_empty());
    }
}
