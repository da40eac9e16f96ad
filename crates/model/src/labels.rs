//! Ground truth in network-input pixels: what target assignment consumes.

use crate::ModelError;
use crate::config::ModelConfig;
use crate::input::InputTransform;
use mtgrasp_data::Sample;
use mtgrasp_geometry::{BBox, GraspRect};

/// A ground-truth object in network-input pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectLabel {
    /// Box, network-input pixels.
    pub bbox: BBox,
    /// Class index (into [`ModelConfig::classes`]).
    pub class: usize,
    /// Classes of the objects under this one (father classes, FC); empty = "none".
    pub parent_classes: Vec<usize>,
    /// Classes of the objects on top of this one (children classes, CC); empty = "none".
    pub child_classes: Vec<usize>,
}

/// A ground-truth grasp in network-input pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspLabel {
    /// The rectangle (rebuilt from the labelled corners), network-input pixels.
    pub rect: GraspRect,
    /// Class of the grasped object; `None` in GD-only mode.
    pub class: Option<usize>,
}

/// Everything one image is labelled with, in network-input pixels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Labels {
    /// Objects (empty for Cornell).
    pub objects: Vec<ObjectLabel>,
    /// Positive grasps.
    pub grasps: Vec<GraspLabel>,
}

/// The FC / CC target of an object: `C + 1` values, 1 at each listed class, and the last
/// ("none") set when the list is empty.
pub fn multi_hot(classes: &[usize], num_classes: usize) -> Vec<f32> {
    let mut v = vec![0.0; num_classes + 1];
    for &c in classes {
        if c < num_classes {
            v[c] = 1.0;
        }
    }
    if classes.is_empty() {
        v[num_classes] = 1.0;
    }
    v
}

impl Labels {
    /// The labels of a data set sample moved into the network input through `transform`.
    ///
    /// - Objects keep their box (mapped as given; boxes come back out of decoding in the
    ///   data set's own convention) and class; FC / CC are the classes of the objects the
    ///   sample lists as parents / children (duplicates merged).
    /// - Positive grasps only, each rebuilt from its corners as the metrics do
    ///   ([`mtgrasp_data::GraspAnn::rect`]); a grasp's class is its object's class when the
    ///   model predicts GD classes.
    /// - A label whose centre falls outside the network input (a crop) is left out: no
    ///   cell can hold it.
    ///
    /// Errors (naming the sample) on a class the model does not know, a relation or grasp
    /// pointing at a missing object, or a grasp with NaN corners.
    pub fn from_sample(
        sample: &Sample,
        transform: &InputTransform,
        cfg: &ModelConfig,
    ) -> Result<Self, ModelError> {
        let err = |message: String| ModelError::Labels {
            sample: sample.id.clone(),
            message,
        };
        let n = cfg.num_classes();
        let size = cfg.input.size as f64;
        let inside = |x: f64, y: f64| (0.0..size).contains(&x) && (0.0..size).contains(&y);
        let mut objects = Vec::new();
        if cfg.od_head().is_some() {
            let class_of = |id: u32| {
                sample.object(id).map(|o| o.class).ok_or_else(|| {
                    err(format!(
                        "relation to object {id}, which is not in the sample"
                    ))
                })
            };
            for o in &sample.objects {
                if o.class >= n {
                    return Err(err(format!(
                        "object {} has class {} but the model has {n} classes",
                        o.index, o.class
                    )));
                }
                let bbox = transform.bbox_to_net(&o.bbox);
                let c = bbox.centre();
                if !bbox.is_finite() || !inside(c.x, c.y) {
                    continue;
                }
                let mut parent_classes = o
                    .parents
                    .iter()
                    .map(|&id| class_of(id))
                    .collect::<Result<Vec<_>, _>>()?;
                let mut child_classes = o
                    .children
                    .iter()
                    .map(|&id| class_of(id))
                    .collect::<Result<Vec<_>, _>>()?;
                for v in [&mut parent_classes, &mut child_classes] {
                    v.sort_unstable();
                    v.dedup();
                }
                objects.push(ObjectLabel {
                    bbox,
                    class: o.class,
                    parent_classes,
                    child_classes,
                });
            }
        }
        let mut grasps = Vec::new();
        for (i, g) in sample.grasps.iter().enumerate() {
            if !g.positive {
                continue;
            }
            let rect = g.rect().map_err(|e| err(format!("grasp {i}: {e}")))?;
            let class = if cfg.gd_has_class() {
                let id = g.object.ok_or_else(|| {
                    err(format!(
                        "grasp {i} names no object; the model predicts grasp classes"
                    ))
                })?;
                let o = sample.object(id).ok_or_else(|| {
                    err(format!(
                        "grasp {i} belongs to object {id}, which is not in the sample"
                    ))
                })?;
                if o.class >= n {
                    return Err(err(format!(
                        "grasp {i}: object {id} has class {} but the model has {n} classes",
                        o.class
                    )));
                }
                Some(o.class)
            } else {
                None
            };
            let rect = transform.rect_to_net(&rect);
            if !rect.is_valid() || !inside(rect.cx, rect.cy) {
                continue;
            }
            grasps.push(GraspLabel { rect, class });
        }
        Ok(Self { objects, grasps })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_data::{GraspAnn, ObjectAnn};
    use mtgrasp_geometry::Point;

    fn sample() -> Sample {
        let obj = |index, class, bbox, parents: Vec<u32>, children: Vec<u32>| ObjectAnn {
            index,
            class,
            bbox,
            difficult: false,
            parents,
            children,
        };
        let corners = GraspRect::new(50.0, 40.0, 20.0, 10.0, 0.2).corners();
        Sample {
            id: "00001".into(),
            image_path: "x.jpg".into(),
            depth_path: None,
            size: Some((200, 100)),
            objects: vec![
                obj(1, 2, BBox::new(10.0, 10.0, 90.0, 70.0), vec![], vec![2, 3]),
                obj(2, 0, BBox::new(40.0, 30.0, 60.0, 50.0), vec![1], vec![]),
                obj(3, 0, BBox::new(20.0, 20.0, 30.0, 30.0), vec![1], vec![]),
            ],
            grasps: vec![
                GraspAnn {
                    corners,
                    object: Some(2),
                    positive: true,
                },
                GraspAnn {
                    corners,
                    object: Some(1),
                    positive: false,
                },
            ],
            object_key: None,
        }
    }

    #[test]
    fn sample_to_network_labels() {
        let cfg = ModelConfig::tiny_vmrd(64, &["box", "banana", "notebook"]);
        let t = InputTransform::letterbox(200, 100, 64);
        let l = Labels::from_sample(&sample(), &t, &cfg).unwrap();
        assert_eq!(l.objects.len(), 3);
        assert_eq!(l.objects[0].child_classes, vec![0]); // two children of class 0, merged
        assert!(l.objects[0].parent_classes.is_empty());
        assert_eq!(l.objects[1].parent_classes, vec![2]);
        assert_eq!(
            multi_hot(&l.objects[0].parent_classes, 3),
            vec![0.0, 0.0, 0.0, 1.0]
        );
        assert_eq!(
            multi_hot(&l.objects[1].parent_classes, 3),
            vec![0.0, 0.0, 1.0, 0.0]
        );
        assert_eq!(l.grasps.len(), 1); // the negative is left out
        assert_eq!(l.grasps[0].class, Some(0));
        let s = 64.0 / 200.0;
        assert!((l.grasps[0].rect.cx - 50.0 * s).abs() < 1e-9);
        assert!((l.grasps[0].rect.cy - (40.0 * s + 16.0)).abs() < 1e-9);
        assert!((l.objects[0].bbox.xmax - 90.0 * s).abs() < 1e-9);
        let p = t.to_net(Point::new(0.0, 0.0));
        assert!((p.y - 16.0).abs() < 1e-12);
    }

    #[test]
    fn bad_samples_are_errors_naming_the_sample() {
        let cfg = ModelConfig::tiny_vmrd(64, &["box", "banana"]);
        let t = InputTransform::letterbox(200, 100, 64);
        let e = Labels::from_sample(&sample(), &t, &cfg)
            .unwrap_err()
            .to_string();
        assert!(e.contains("00001") && e.contains("class 2"), "{e}");
        let cfg = ModelConfig::tiny_vmrd(64, &["box", "banana", "notebook"]);
        let mut s = sample();
        s.objects[1].parents = vec![9];
        let e = Labels::from_sample(&s, &t, &cfg).unwrap_err().to_string();
        assert!(e.contains("object 9"), "{e}");
        let mut s = sample();
        s.grasps[0].corners[1].x = f64::NAN;
        assert!(Labels::from_sample(&s, &t, &cfg).is_err());
    }

    #[test]
    fn gd_only_and_crops_drop_what_they_cannot_use() {
        let cfg = ModelConfig::tiny_cornell(64, crate::InputMode::Rgb);
        let mut s = sample();
        s.grasps[0].object = None;
        // crop far from the grasp: nothing left
        let t = InputTransform::crop(200, 100, 120.0, 0.0, 64, 64);
        let l = Labels::from_sample(&s, &t, &cfg).unwrap();
        assert!(l.objects.is_empty() && l.grasps.is_empty());
        let t = InputTransform::letterbox(200, 100, 64);
        let l = Labels::from_sample(&s, &t, &cfg).unwrap();
        assert_eq!(l.grasps.len(), 1);
        assert_eq!(l.grasps[0].class, None);
    }
}
