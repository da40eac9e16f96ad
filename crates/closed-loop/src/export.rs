//! Every step's frame with its exact labels, written as a VMRD-layout data set
//! (`mtgrasp sim-bench --export-frames DIR`): the piles the loop sees from its second
//! step on (after one, two, three removals, as the perception's picks left them), which
//! no pile that `synth` drops shows, to be mixed into training.
//!
//! The labels are made the way `synth` makes them, from the same world: the boxes and
//! "annotated" / "difficult" flags of the visible pixels, the contact graph's "lies on"
//! relations between annotated objects, and the gripper's positive grasps of every
//! annotated object (projected with the camera, jaw size of the run's gripper). Object
//! indices are the pile's (1-based), so one object keeps its index across a trial's
//! frames. A sample's id is `TRIAL-VARIANT-STEP` (`ss-3-004-oracle-01`).

use crate::Truth;
use mtgrasp_data::image_io::{DepthImage, RgbImage};
use mtgrasp_data::vmrd::{self, ImageSet};
use mtgrasp_data::{GraspAnn, ObjectAnn, Sample, VMRD_CLASSES};
use mtgrasp_sim::SimError;
use mtgrasp_sim::camera::Camera;
use mtgrasp_sim::grasp::Verdict;
use mtgrasp_sim::labels::parents_and_children;
use mtgrasp_sim::library::ObjectModel;
use mtgrasp_sim::render::Frame;
use std::path::{Path, PathBuf};

/// The image set every exported frame is listed in.
pub const EXPORT_IMAGE_SET: &str = "trainval";

/// The id of step `step` (0-based) of trial `trial` with perception `variant`.
pub fn frame_id(trial: &str, variant: &str, step: u32) -> String {
    format!("{trial}-{variant}-{step:02}")
}

/// What one step's frame is made of.
pub(crate) struct StepFrame<'a> {
    pub id: String,
    pub frame: &'a Frame,
    pub truth: &'a Truth,
    pub models: &'a [ObjectModel],
    /// Each object's pile index (the frame's objects are those still on the table).
    pub present: &'a [usize],
    pub camera: &'a Camera,
    /// The gripper's jaw size, metres (the grasp rectangles' height).
    pub jaw_size: f32,
}

/// The labelled sample of one step, with paths as written under `root`.
pub(crate) fn step_sample(root: &Path, s: &StepFrame<'_>) -> Result<Sample, SimError> {
    let t = s.truth;
    let n = t.visibility.len();
    if s.models.len() != n || s.present.len() != n {
        return Err(SimError::invalid(format!(
            "frame {}: {n} visibilities for {} models and {} objects",
            s.id,
            s.models.len(),
            s.present.len()
        )));
    }
    let annotated = |o: usize| t.visibility[o].annotated && t.visibility[o].bbox.is_some();
    let index = |o: usize| (s.present[o] + 1) as u32;
    let mut objects = Vec::new();
    for o in 0..n {
        let (true, Some(bbox)) = (annotated(o), t.visibility[o].bbox) else {
            continue;
        };
        let (parents, children) =
            parents_and_children(&t.relations, o, |k| k < n && annotated(k), index);
        objects.push(ObjectAnn {
            index: index(o),
            class: s.models[o].class,
            bbox,
            difficult: t.visibility[o].difficult,
            parents,
            children,
        });
    }
    let mut grasps = Vec::new();
    for g in &t.grasps {
        if g.verdict != Verdict::Ok || g.object >= n || !annotated(g.object) {
            continue;
        }
        let corners = g
            .image_corners(s.camera, s.jaw_size)
            .ok_or_else(|| SimError::invalid(format!("frame {}: grasp behind the camera", s.id)))?;
        grasps.push(GraspAnn {
            corners,
            object: Some(index(g.object)),
            positive: true,
        });
    }
    Ok(Sample {
        id: s.id.clone(),
        image_path: root.join(vmrd::IMAGES_DIR).join(format!("{}.jpg", s.id)),
        depth_path: Some(vmrd::depth_path(root, &s.id)),
        size: Some((s.frame.width, s.frame.height)),
        objects,
        grasps,
        object_key: None,
    })
}

/// Writes one step's images and labels under `root` (each file atomically).
pub(crate) fn write_step_frame(root: &Path, s: &StepFrame<'_>) -> Result<(), SimError> {
    let sample = step_sample(root, s)?;
    let f = s.frame;
    let rgb = RgbImage::from_raw(f.width, f.height, f.rgb.clone())
        .ok_or_else(|| SimError::invalid("colour image has the wrong size"))?;
    // VMRD stores z-depth in millimetres; the sensor's depth is z-depth in metres.
    let depth = DepthImage::from_vec(f.width, f.height, f.sensor_depth.clone())
        .ok_or_else(|| SimError::invalid("depth image has the wrong size"))?;
    let classes: Vec<String> = VMRD_CLASSES.iter().map(|c| c.to_string()).collect();
    vmrd::write_images(root, &s.id, &rgb, Some(&depth))?;
    vmrd::write_sample(root, &sample, &classes)?;
    Ok(())
}

/// Lists `ids` as the export's image set (`ImageSets/Main/trainval.txt`), written last so
/// that a data set with an image set is a finished one.
pub fn write_export_image_set(root: &Path, ids: &[String]) -> Result<PathBuf, SimError> {
    vmrd::write_image_set(root, &ImageSet::new(EXPORT_IMAGE_SET, ids.iter().cloned()))?;
    Ok(vmrd::image_set_path(root, EXPORT_IMAGE_SET))
}
