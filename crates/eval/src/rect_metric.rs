//! The rectangle metric: is a predicted grasp rectangle "the same grasp" as a labelled one?

use crate::EvalError;
use mtgrasp_geometry::{
    GraspRect, Point, RasterCanvas, angle_diff_mod_pi, raster_polygon_iou, rect_iou,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// How the Jaccard index of two grasp rectangles is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum IouKind {
    /// Exact polygon intersection ([`rect_iou`]): what the Cornell literature and the VMRD
    /// reference (OpenCV `rotatedRectangleIntersection`) compute. The default.
    #[default]
    Exact,
    /// The GR-ConvNet / GG-CNN evaluation's rule (`GraspRectangle.iou`), only to
    /// reproduce those peers' numbers: labelled corners rounded to whole pixels, both
    /// quadrilaterals filled as given with `skimage.draw.polygon`'s pixel rule
    /// ([`raster_polygon_iou`]), angles taken from the same corners, and an angle test that
    /// passes *at* the threshold (the peer rejects only `> pi / 6`). See
    /// [`RectMetric::compare_corners`].
    Raster,
}

/// Thresholds of the rectangle metric (SPEC section 4): a predicted rectangle matches a
/// labelled one when their angle difference modulo pi is **under** `angle_threshold_deg`
/// and their IoU is **over** `iou_threshold` (both strict, as in the reference code).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RectMetric {
    /// Jaccard index a match must exceed (strictly). Default 0.25; 0.3, 0.35, ... are
    /// the stricter variants papers report.
    pub iou_threshold: f64,
    /// Largest angle difference (modulo 180 degrees) a match may have, strictly below, in
    /// degrees. Default 30.
    pub angle_threshold_deg: f64,
    /// Exact polygon IoU (default) or the GG-CNN pixel raster.
    pub iou: IouKind,
}

impl Default for RectMetric {
    fn default() -> Self {
        Self {
            iou_threshold: 0.25,
            angle_threshold_deg: 30.0,
            iou: IouKind::Exact,
        }
    }
}

/// How one predicted rectangle compares with one labelled rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectComparison {
    /// Jaccard index, in `[0, 1]` (0 for degenerate rectangles).
    pub iou: f64,
    /// Angle difference modulo 180 degrees, in `[0, 90]` degrees (NaN for NaN angles).
    pub angle_diff_deg: f64,
    /// Whether both thresholds are met.
    pub matches: bool,
}

impl RectMetric {
    /// Checks that the thresholds are usable numbers.
    pub fn validate(&self) -> Result<(), EvalError> {
        if !(self.iou_threshold.is_finite() && (0.0..1.0).contains(&self.iou_threshold)) {
            return Err(EvalError::InvalidOptions(format!(
                "grasp IoU threshold must be in [0, 1), got {}",
                self.iou_threshold
            )));
        }
        if !(self.angle_threshold_deg.is_finite()
            && self.angle_threshold_deg > 0.0
            && self.angle_threshold_deg <= 90.0)
        {
            return Err(EvalError::InvalidOptions(format!(
                "angle threshold must be in (0, 90] degrees, got {}",
                self.angle_threshold_deg
            )));
        }
        Ok(())
    }

    /// The Jaccard index of a predicted rectangle `a` and a labelled one `b` with this
    /// metric's IoU kind ([`IouKind::Raster`] fills their corners, `b`'s rounded).
    pub fn iou(&self, a: &GraspRect, b: &GraspRect) -> f64 {
        match self.iou {
            IouKind::Exact => rect_iou(a, b),
            IouKind::Raster => {
                if !(a.is_valid() && b.is_valid()) {
                    return 0.0;
                }
                raster_iou(&a.corners(), &b.corners())
            }
        }
    }

    /// Compares a predicted rectangle with a labelled one. Both should already be rebuilt
    /// from their corners ([`GraspRect::from_corners`]) as the reference does. With
    /// [`IouKind::Raster`] this is [`RectMetric::compare_corners`] on their corners.
    pub fn compare(&self, predicted: &GraspRect, labelled: &GraspRect) -> RectComparison {
        if self.iou == IouKind::Raster {
            let valid = predicted.is_valid() && labelled.is_valid();
            return self.raster_compare(&predicted.corners(), &labelled.corners(), valid);
        }
        let angle_diff_deg = angle_diff_mod_pi(predicted.angle, labelled.angle).to_degrees();
        let iou = self.iou(predicted, labelled);
        RectComparison {
            iou,
            angle_diff_deg,
            matches: angle_diff_deg < self.angle_threshold_deg && iou > self.iou_threshold,
        }
    }

    /// Whether `predicted` matches `labelled`; skips the IoU when the angle already fails.
    pub fn matches(&self, predicted: &GraspRect, labelled: &GraspRect) -> bool {
        if self.iou == IouKind::Raster {
            return self.compare(predicted, labelled).matches;
        }
        let angle_diff_deg = angle_diff_mod_pi(predicted.angle, labelled.angle).to_degrees();
        angle_diff_deg < self.angle_threshold_deg
            && self.iou(predicted, labelled) > self.iou_threshold
    }

    /// Compares a predicted grasp with a labelled one given by their corners (`p0 -> p1`
    /// along the opening), as a predictions file and a data set give them.
    ///
    /// [`IouKind::Exact`]: both are rebuilt ([`GraspRect::from_corners`]) and
    /// [`RectMetric::compare`]d; non-finite corners never match.
    ///
    /// [`IouKind::Raster`]: GR-ConvNet's / GG-CNN's `GraspRectangle.iou` and
    /// `calculate_iou_match`, step by step:
    /// 1. the labelled corners are rounded to whole pixels, halves to even (their Cornell
    ///    loader's `int(round(float(v)))`); the predicted ones are used as given;
    /// 2. each angle is that of `p0 -> p1` taken anticlockwise, `(atan2(-dy, dx) + pi/2)
    ///    mod pi - pi/2`, and their difference is wrapped the same way; the test fails only
    ///    when it exceeds the threshold (`> pi/6` for 30 degrees), so exactly 30 passes;
    /// 3. the IoU fills both quadrilaterals as given, `skimage.draw.polygon`'s way
    ///    ([`raster_polygon_iou`], on [`RasterCanvas::default`]), and must exceed
    ///    `iou_threshold` strictly.
    pub fn compare_corners(&self, predicted: &[Point; 4], labelled: &[Point; 4]) -> RectComparison {
        match self.iou {
            IouKind::Exact => {
                match (
                    GraspRect::from_corners(predicted),
                    GraspRect::from_corners(labelled),
                ) {
                    (Ok(p), Ok(l)) => self.compare(&p, &l),
                    _ => RectComparison {
                        iou: 0.0,
                        angle_diff_deg: f64::NAN,
                        matches: false,
                    },
                }
            }
            IouKind::Raster => self.raster_compare(predicted, labelled, true),
        }
    }

    /// Whether `predicted` matches `labelled`, given by their corners (see
    /// [`RectMetric::compare_corners`]); skips the IoU when the angle already fails.
    pub fn matches_corners(&self, predicted: &[Point; 4], labelled: &[Point; 4]) -> bool {
        match self.iou {
            IouKind::Exact => self.compare_corners(predicted, labelled).matches,
            IouKind::Raster => {
                let gt = round_corners(labelled);
                peer_angle_diff(predicted, &gt) <= self.angle_threshold_rad()
                    && raster_polygon_iou(predicted, &gt, RasterCanvas::default())
                        > self.iou_threshold
            }
        }
    }

    /// The angle threshold in radians as the peer writes it: `pi / 6` for 30 degrees.
    fn angle_threshold_rad(&self) -> f64 {
        PI / (180.0 / self.angle_threshold_deg)
    }

    fn raster_compare(
        &self,
        predicted: &[Point; 4],
        labelled: &[Point; 4],
        valid: bool,
    ) -> RectComparison {
        let gt = round_corners(labelled);
        let diff = peer_angle_diff(predicted, &gt);
        let iou = if valid {
            raster_polygon_iou(predicted, &gt, RasterCanvas::default())
        } else {
            0.0
        };
        RectComparison {
            iou,
            angle_diff_deg: diff.to_degrees(),
            matches: diff <= self.angle_threshold_rad() && iou > self.iou_threshold,
        }
    }

    /// Whether `predicted` matches any of `labelled`.
    pub fn matches_any(&self, predicted: &GraspRect, labelled: &[GraspRect]) -> bool {
        labelled.iter().any(|g| self.matches(predicted, g))
    }
}

/// Labelled corners as the peers' Cornell loader reads them: whole pixels, halves to even.
fn round_corners(c: &[Point; 4]) -> [Point; 4] {
    c.map(|p| Point::new(p.x.round_ties_even(), p.y.round_ties_even()))
}

/// Raster IoU of predicted corners and (rounded) labelled corners.
fn raster_iou(predicted: &[Point; 4], labelled: &[Point; 4]) -> f64 {
    raster_polygon_iou(predicted, &round_corners(labelled), RasterCanvas::default())
}

/// `(v + pi/2) mod pi - pi/2` with Python's (numpy's) float modulo.
fn wrap(v: f64) -> f64 {
    (v + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2
}

/// The peers' `GraspRectangle.angle`: `p0 -> p1` anticlockwise in the image, wrapped.
/// `-dy` is negated as the integer it is for rounded corners (`0.0 - dy` gives `+0`).
fn peer_angle(c: &[Point; 4], integer: bool) -> f64 {
    let (dx, dy) = (c[1].x - c[0].x, c[1].y - c[0].y);
    let minus_dy = if integer { 0.0 - dy } else { -dy };
    wrap(minus_dy.atan2(dx))
}

/// `abs((pred.angle - gt.angle + pi/2) % pi - pi/2)`, radians in `[0, pi/2]` (NaN for
/// non-finite corners).
fn peer_angle_diff(predicted: &[Point; 4], rounded_gt: &[Point; 4]) -> f64 {
    wrap(peer_angle(predicted, false) - peer_angle(rounded_gt, true)).abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_geometry::Point;

    #[test]
    fn thresholds_are_strict_and_angles_pi_periodic() {
        let m = RectMetric::default();
        let gt = GraspRect::new(100.0, 100.0, 60.0, 20.0, 0.0);
        assert!(m.matches(&gt, &gt));
        // theta + pi is the same grasp
        let flipped = GraspRect {
            angle: std::f64::consts::PI,
            ..gt
        };
        assert!(m.matches(&flipped, &gt));
        // 29 degrees off: passes the angle test (IoU of a 60x20 rectangle turned 29 degrees
        // about its centre is still well above 0.25)
        let turned = GraspRect {
            angle: 29f64.to_radians(),
            ..gt
        };
        let c = m.compare(&turned, &gt);
        assert!(c.iou > 0.25 && (c.angle_diff_deg - 29.0).abs() < 1e-9 && c.matches);
        // 31 degrees off fails whatever the IoU
        let turned = GraspRect {
            angle: (-31f64).to_radians(),
            ..gt
        };
        assert!(!m.matches(&turned, &gt));
        // IoU exactly at the threshold fails (strict): a 60x20 and a 60x20 shifted by 36
        // along the opening overlap 24x20, IoU 480 / 1920 = 0.25
        let shifted = gt.translated(36.0, 0.0);
        let c = m.compare(&shifted, &gt);
        assert!((c.iou - 0.25).abs() < 1e-12, "{}", c.iou);
        let strict = RectMetric {
            iou_threshold: 0.2,
            ..m
        };
        assert!(strict.matches(&shifted, &gt));
        assert!(m.matches_any(&gt, &[shifted, gt]));
        assert!(!m.matches_any(&gt, &[]));
    }

    #[test]
    fn raster_kind_uses_the_pixel_lattice() {
        let m = RectMetric {
            iou: IouKind::Raster,
            ..RectMetric::default()
        };
        let a = GraspRect::from_corners(&[
            Point::new(10.0, 10.0),
            Point::new(13.0, 10.0),
            Point::new(13.0, 12.0),
            Point::new(10.0, 12.0),
        ])
        .unwrap();
        // 4x3 lattice points each; shifted by one column: 3x3 shared of 5x3
        let b = a.translated(1.0, 0.0);
        assert!((m.iou(&a, &b) - 9.0 / 15.0).abs() < 1e-12);
        assert!((RectMetric::default().iou(&a, &b) - 4.0 / 8.0).abs() < 1e-12);
    }

    type Corners = [(f64, f64); 4];

    fn quad(c: Corners) -> [Point; 4] {
        c.map(|(x, y)| Point::new(x, y))
    }

    fn raster() -> RectMetric {
        RectMetric {
            iou: IouKind::Raster,
            ..RectMetric::default()
        }
    }

    #[test]
    fn raster_rounds_labelled_corners_and_fills_quads_as_given() {
        let m = raster();
        // labelled corners round halves to even: 10.5 -> 10, 13.5 -> 14, 10.4 -> 10,
        // 12.6 -> 13: a 5 x 4 pixel block; the prediction with the same corners unrounded
        // fills columns 11..=13 and rows 11..=12, 6 pixels inside it: IoU 6 / 20
        let labelled = quad([(10.5, 10.4), (13.5, 10.4), (13.5, 12.6), (10.5, 12.6)]);
        let c = m.compare_corners(&labelled, &labelled);
        assert_eq!(c.iou, 0.3);
        assert!(c.matches && m.matches_corners(&labelled, &labelled));
        assert_eq!(c.angle_diff_deg, 0.0);
        // the exact metric sees the same rectangle twice
        assert!(
            (RectMetric::default()
                .compare_corners(&labelled, &labelled)
                .iou
                - 1.0)
                .abs()
                < 1e-12
        );

        // a non-rectangular labelled quadrilateral is filled as it is, not rebuilt: the
        // trapezoid (0,0) (2,0) (4,4) (0,4) fills 19 pixels, of which the 3 x 5 block
        // x 0..=2, y 0..=4 covers 15 (its rebuilt rectangle, 2 x 4.47 turned, would not)
        let trapezoid = quad([(0., 0.), (2., 0.), (4., 4.), (0., 4.)]);
        let block = quad([(0., 0.), (2., 0.), (2., 4.), (0., 4.)]);
        assert_eq!(m.compare_corners(&block, &trapezoid).iou, 15.0 / 19.0);

        // IoU exactly 0.25 does not match: 10 and 10 pixels sharing 4
        let gt = quad([(0., 0.), (4., 0.), (4., 1.), (0., 1.)]);
        let pred = quad([(3., 0.), (7., 0.), (7., 1.), (3., 1.)]);
        let c = m.compare_corners(&pred, &gt);
        assert_eq!(c.iou, 0.25);
        assert!(!c.matches && !m.matches_corners(&pred, &gt));
        let looser = RectMetric {
            iou_threshold: 0.24,
            ..m
        };
        assert!(looser.matches_corners(&pred, &gt));

        // non-finite corners never match
        let mut nan = pred;
        nan[1].x = f64::NAN;
        assert!(!m.matches_corners(&nan, &gt) && !m.compare_corners(&nan, &gt).matches);
        assert_eq!(m.compare_corners(&nan, &gt).iou, 0.0);
    }

    /// The angle test at 30 degrees, by the peer's arithmetic (computed with its code): a
    /// 20 x 10 grasp at (50, 50) turned by `t` (f64 arithmetic) anticlockwise against the horizontal 20 x 10
    /// ground truth x 40..60, y 45..55. Its IoU is far above 0, so only the angle decides.
    #[test]
    fn raster_angle_test_at_thirty_degrees() {
        let m = RectMetric {
            iou_threshold: 0.0,
            ..raster()
        };
        let gt = quad([(40., 45.), (60., 45.), (60., 55.), (40., 55.)]);
        let table: &[(&str, Corners, bool)] = &[
            (
                "pi/6",
                [
                    (38.83974596215561, 50.66987298107781),
                    (56.16025403784439, 40.66987298107781),
                    (61.16025403784439, 49.33012701892219),
                    (43.83974596215561, 59.33012701892219),
                ],
                true,
            ),
            (
                "pi/6 + 2.2e-16",
                [
                    (38.83974596215562, 50.66987298107781),
                    (56.16025403784438, 40.66987298107781),
                    (61.16025403784438, 49.33012701892219),
                    (43.83974596215562, 59.33012701892219),
                ],
                false,
            ),
            (
                "-pi/6",
                [
                    (43.83974596215561, 40.66987298107781),
                    (61.16025403784439, 50.66987298107781),
                    (56.16025403784439, 59.33012701892219),
                    (38.83974596215561, 49.33012701892219),
                ],
                true,
            ),
            (
                "-pi/6 - 2.2e-16",
                [
                    (43.83974596215562, 40.66987298107781),
                    (61.16025403784438, 50.66987298107781),
                    (56.16025403784438, 59.33012701892219),
                    (38.83974596215562, 49.33012701892219),
                ],
                false,
            ),
            // 150 degrees, the corners listed from the other end: the same grasp
            (
                "pi - pi/6",
                [
                    (56.16025403784439, 59.33012701892219),
                    (38.83974596215561, 49.33012701892219),
                    (43.83974596215561, 40.66987298107781),
                    (61.16025403784439, 50.66987298107781),
                ],
                true,
            ),
        ];
        for (t, c, accept) in table {
            let pred = quad(*c);
            let r = m.compare_corners(&pred, &gt);
            assert!(r.iou > 0.2, "{t}");
            assert_eq!(r.matches, *accept, "turned {t}: {}", r.angle_diff_deg);
            assert_eq!(m.matches_corners(&pred, &gt), *accept, "{t}");
            assert!((r.angle_diff_deg - 30.0).abs() < 1e-9);
        }
    }

    fn rect() -> impl proptest::strategy::Strategy<Value = GraspRect> {
        use proptest::prelude::*;
        (
            0.0f64..200.0,
            0.0f64..200.0,
            2.0f64..80.0,
            2.0f64..40.0,
            -4.0f64..4.0,
        )
            .prop_map(|(x, y, w, h, a)| GraspRect::new(x, y, w, h, a))
    }

    proptest::proptest! {
        #[test]
        fn comparison_is_symmetric_periodic_and_translation_invariant(
            a in rect(), b in rect(), dx in -100.0f64..100.0, dy in -100.0f64..100.0, k in -2i32..3
        ) {
            let m = RectMetric::default();
            let c = m.compare(&a, &b);
            proptest::prop_assert!((0.0..=1.0).contains(&c.iou));
            proptest::prop_assert!((0.0..=90.0 + 1e-9).contains(&c.angle_diff_deg));
            let sym = m.compare(&b, &a);
            proptest::prop_assert!((c.iou - sym.iou).abs() < 1e-9);
            proptest::prop_assert!((c.angle_diff_deg - sym.angle_diff_deg).abs() < 1e-9);
            let turned = GraspRect { angle: a.angle + f64::from(k) * std::f64::consts::PI, ..a };
            let moved = m.compare(&turned.translated(dx, dy), &b.translated(dx, dy));
            proptest::prop_assert!((c.iou - moved.iou).abs() < 1e-9);
            proptest::prop_assert!((c.angle_diff_deg - moved.angle_diff_deg).abs() < 1e-9);
            // `matches` is `compare(..).matches`, and agrees with `matches_any`
            proptest::prop_assert_eq!(m.matches(&a, &b), c.matches);
            proptest::prop_assert_eq!(m.matches_any(&a, &[b]), c.matches);
        }
    }

    #[test]
    fn bad_thresholds_are_rejected() {
        for m in [
            RectMetric {
                iou_threshold: f64::NAN,
                ..RectMetric::default()
            },
            RectMetric {
                iou_threshold: 1.0,
                ..RectMetric::default()
            },
            RectMetric {
                angle_threshold_deg: 0.0,
                ..RectMetric::default()
            },
        ] {
            assert!(m.validate().is_err());
        }
        assert!(RectMetric::default().validate().is_ok());
    }
}
