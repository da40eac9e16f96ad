//! Plane geometry for grasp detection, with no knowledge of files or networks.
//!
//! Conventions used everywhere in mtgrasp:
//! - coordinates are **pixels** of the image they belong to, `x` to the right (column),
//!   `y` down (row), as `f64`;
//! - angles are **radians** measured in that image frame (so a positive angle turns
//!   clockwise on screen), and a grasp angle is **pi-periodic**: `theta` and `theta + pi`
//!   are the same grasp;
//! - a grasp rectangle's corners follow the Cornell / VMRD convention: `p0 -> p1` is the
//!   gripper opening (the rectangle's `width`), `p1 -> p2` the jaw size (`height`).
//!
//! What it provides: [`GraspRect`] and its corners, [`BBox`], exact convex-polygon
//! intersection ([`convex_intersection_area`]) and from it [`rect_iou`] and
//! [`rect_bbox_iou`], the pixel-raster IoU of GR-ConvNet's evaluation
//! ([`raster_polygon_iou`], `skimage.draw.polygon`'s rule), [`angle_diff_mod_pi`], and greedy NMS over boxes ([`nms_boxes`]) and
//! oriented rectangles ([`nms_rects`]); and in [`camera`], the one step into 3-D: a grasp
//! rectangle and a depth image to a metric gripper pose ([`camera::grasp_pose`]). Everything that can meet bad numbers returns `0`
//! or an error, never panics.

mod angle;
mod bbox;
pub mod camera;
mod error;
mod nms;
mod polygon;
mod raster;
mod rect;

pub use angle::{angle_diff_mod_pi, wrap_half_pi};
pub use bbox::BBox;
pub use error::GeometryError;
pub use nms::{nms_boxes, nms_by, nms_rects};
pub use polygon::{
    convex_intersection_area, polygon_area, quad_iou, rect_bbox_intersection, rect_bbox_iou,
    rect_intersection, rect_iou, try_rect_iou,
};
pub use raster::{
    RasterCanvas, raster_polygon_counts, raster_polygon_iou, raster_polygon_pixels, raster_rect_iou,
};
pub use rect::GraspRect;

use serde::{Deserialize, Serialize};

/// A point in image pixels (`x` = column, `y` = row, both 0-based and continuous).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// Column, pixels.
    pub x: f64,
    /// Row, pixels (down is positive).
    pub y: f64,
}

impl Point {
    /// A point from its column and row.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Whether both coordinates are finite (no NaN, no infinity).
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    /// Euclidean distance to `other`, pixels.
    pub fn dist(&self, other: &Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}
