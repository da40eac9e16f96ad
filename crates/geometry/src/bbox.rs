//! Axis-aligned boxes.

use crate::{GeometryError, Point};
use serde::{Deserialize, Serialize};

/// An axis-aligned box in image pixels, `xmin <= xmax`, `ymin <= ymax`, continuous
/// coordinates (the box spans `[xmin, xmax] x [ymin, ymax]`).
///
/// VOC-style files store inclusive 1-based pixel indices; [`BBox::iou_voc`] reproduces the
/// VOC "+1" convention (width = `xmax - xmin + 1`) used by the reference evaluation code.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BBox {
    /// Left edge, pixels.
    pub xmin: f64,
    /// Top edge, pixels.
    pub ymin: f64,
    /// Right edge, pixels.
    pub xmax: f64,
    /// Bottom edge, pixels.
    pub ymax: f64,
}

impl BBox {
    /// A box from its edges (not reordered; see [`BBox::validate`]).
    pub const fn new(xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> Self {
        Self {
            xmin,
            ymin,
            xmax,
            ymax,
        }
    }

    /// A box from its centre and size, pixels.
    pub fn from_centre(cx: f64, cy: f64, w: f64, h: f64) -> Self {
        Self::new(cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0)
    }

    /// The smallest box enclosing the points (an empty slice gives a NaN box).
    pub fn enclosing(pts: &[Point]) -> Self {
        let mut b = Self::new(
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in pts {
            b.xmin = b.xmin.min(p.x);
            b.ymin = b.ymin.min(p.y);
            b.xmax = b.xmax.max(p.x);
            b.ymax = b.ymax.max(p.y);
        }
        if pts.is_empty() {
            Self::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN)
        } else {
            b
        }
    }

    /// Whether all four edges are finite numbers.
    pub fn is_finite(&self) -> bool {
        [self.xmin, self.ymin, self.xmax, self.ymax]
            .iter()
            .all(|v| v.is_finite())
    }

    /// Width, pixels (continuous convention).
    pub fn width(&self) -> f64 {
        self.xmax - self.xmin
    }

    /// Height, pixels (continuous convention).
    pub fn height(&self) -> f64 {
        self.ymax - self.ymin
    }

    /// Centre `(x, y)`, pixels.
    pub fn centre(&self) -> Point {
        Point::new((self.xmin + self.xmax) / 2.0, (self.ymin + self.ymax) / 2.0)
    }

    /// Area, square pixels; 0 for inverted or NaN boxes.
    pub fn area(&self) -> f64 {
        if !self.is_finite() {
            return 0.0;
        }
        self.width().max(0.0) * self.height().max(0.0)
    }

    /// Whether the box is finite with `xmin < xmax` and `ymin < ymax`.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let f = [self.xmin, self.ymin, self.xmax, self.ymax];
        if !f.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NonFinite("box"));
        }
        if self.xmax <= self.xmin || self.ymax <= self.ymin {
            return Err(GeometryError::Degenerate {
                what: "box",
                width: self.width(),
                height: self.height(),
            });
        }
        Ok(())
    }

    /// The four corners, clockwise on screen from the top-left.
    pub fn corners(&self) -> [Point; 4] {
        [
            Point::new(self.xmin, self.ymin),
            Point::new(self.xmax, self.ymin),
            Point::new(self.xmax, self.ymax),
            Point::new(self.xmin, self.ymax),
        ]
    }

    /// Area of the overlap with `other`, square pixels (continuous convention).
    pub fn intersection(&self, other: &BBox) -> f64 {
        if !(self.is_finite() && other.is_finite()) {
            return 0.0;
        }
        let w = self.xmax.min(other.xmax) - self.xmin.max(other.xmin);
        let h = self.ymax.min(other.ymax) - self.ymin.max(other.ymin);
        let a = w.max(0.0) * h.max(0.0);
        if a.is_nan() { 0.0 } else { a }
    }

    /// Intersection over union, continuous convention; 0 when either box is empty or NaN.
    pub fn iou(&self, other: &BBox) -> f64 {
        let inter = self.intersection(other);
        let union = self.area() + other.area() - inter;
        if union > 0.0 && inter.is_finite() {
            (inter / union).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Intersection over union with the VOC "+1" pixel convention of the reference code
    /// (`width = xmax - xmin + 1`, inclusive pixel indices). 0 for NaN boxes.
    pub fn iou_voc(&self, other: &BBox) -> f64 {
        if !(self.is_finite() && other.is_finite()) {
            return 0.0;
        }
        let iw = self.xmax.min(other.xmax) - self.xmin.max(other.xmin) + 1.0;
        let ih = self.ymax.min(other.ymax) - self.ymin.max(other.ymin) + 1.0;
        let inter = iw.max(0.0) * ih.max(0.0);
        let area = |b: &BBox| (b.xmax - b.xmin + 1.0) * (b.ymax - b.ymin + 1.0);
        let union = area(self) + area(other) - inter;
        let v = inter / union;
        if v.is_finite() && union > 0.0 {
            v.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The box clipped to `[0, width] x [0, height]`.
    pub fn clipped(&self, width: f64, height: f64) -> Self {
        Self::new(
            self.xmin.clamp(0.0, width),
            self.ymin.clamp(0.0, height),
            self.xmax.clamp(0.0, width),
            self.ymax.clamp(0.0, height),
        )
    }

    /// Whether `p` lies in the box (edges included).
    pub fn contains(&self, p: &Point) -> bool {
        p.x >= self.xmin && p.x <= self.xmax && p.y >= self.ymin && p.y <= self.ymax
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_conventions() {
        let a = BBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-12);
        // VOC: 11x11 boxes overlapping 6x11.
        assert!((a.iou_voc(&b) - 66.0 / (121.0 + 121.0 - 66.0)).abs() < 1e-12);
        assert_eq!(a.iou(&BBox::new(f64::NAN, 0.0, 1.0, 1.0)), 0.0);
        assert_eq!(a.iou(&BBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert!((a.iou(&a) - 1.0).abs() < 1e-12);
        assert!(BBox::new(1.0, 1.0, 1.0, 2.0).validate().is_err());
    }
}
