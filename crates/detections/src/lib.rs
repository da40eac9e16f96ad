//! Raw detections as the network decodes them, before post-processing: one
//! [`ObjectDet`] per object anchor, one [`GraspDet`] per grasp anchor, in image pixels.
//!
//! This crate exists so that the two sides of these types need nothing of each other:
//! the network stack (`mtgrasp-model` decodes its heads into them, and `mtgrasp-onnx`,
//! `mtgrasp-infer` above it) needs neither post-processing nor drawing, and the
//! post-processing (`mtgrasp-scene`, which turns them into a scene) needs no tensors. It
//! holds the types and their scores only; NMS is `mtgrasp-geometry`'s, everything after
//! it `mtgrasp-scene`'s (which re-exports both types).

use mtgrasp_geometry::{BBox, GraspRect};
use serde::{Deserialize, Serialize};

/// Index of the largest value (first on ties; NaN never wins); 0 for an empty slice.
fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] || v[best].is_nan() {
            best = i;
        }
    }
    best
}

/// One decoded object detection (a single anchor of the OD head), in image pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectDet {
    /// Box, 0-based image pixels.
    pub bbox: BBox,
    /// Probability that an object is there (`sigmoid(t_pr)`).
    pub objectness: f32,
    /// Class distribution (softmax) over the `C` object classes.
    pub class_probs: Vec<f32>,
    /// Father classes (objects *under* this one): `C + 1` independent sigmoid scores,
    /// the last one meaning "none".
    pub fc: Vec<f32>,
    /// Children classes (objects *on top of* this one): `C + 1` sigmoid scores, last =
    /// "none".
    pub cc: Vec<f32>,
}

impl ObjectDet {
    /// The most likely class.
    pub fn class(&self) -> usize {
        argmax(&self.class_probs)
    }

    /// Detection score: objectness times the best class probability (YOLOv3's score).
    pub fn score(&self) -> f32 {
        self.objectness * self.class_probs.get(self.class()).copied().unwrap_or(0.0)
    }
}

/// One decoded grasp detection (a single anchor of the GD head), in image pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspDet {
    /// The oriented rectangle (pi-periodic angle, radians).
    pub rect: GraspRect,
    /// Probability that the rectangle is a good grasp (`sigmoid(t_pr)`).
    pub graspability: f32,
    /// Class distribution (softmax) of the object being grasped; empty in GD-only mode
    /// (Cornell).
    pub class_probs: Vec<f32>,
}

impl GraspDet {
    /// The most likely class of the grasped object (`None` in GD-only mode).
    pub fn class(&self) -> Option<usize> {
        (!self.class_probs.is_empty()).then(|| argmax(&self.class_probs))
    }

    /// Detection score: graspability times the best class probability (graspability
    /// alone in GD-only mode).
    pub fn score(&self) -> f32 {
        match self.class() {
            Some(c) => self.graspability * self.class_probs[c],
            None => self.graspability,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_handles_nan_and_ties() {
        assert_eq!(argmax(&[0.1, 0.5, 0.5]), 1);
        assert_eq!(argmax(&[f32::NAN, 0.2]), 1);
        assert_eq!(argmax(&[]), 0);
    }
}
