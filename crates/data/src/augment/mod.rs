//! Label-preserving augmentation over (RGB, optional depth, objects, grasps).
//!
//! Geometric transforms move the pixels and the labels together, exactly:
//! [`flip_horizontal`], [`flip_vertical`], [`rotate90`] (lossless pixel permutations),
//! [`rotate_about`] (a small rotation, bilinear RGB / nearest depth), and [`crop`] (a patch,
//! e.g. the paper's 360x360 Cornell crop around the grasps, [`crop_around_labels`]).
//! Photometric ones touch pixels only: [`colour_jitter`] (brightness, contrast, saturation,
//! hue) and [`depth_noise`] (Gaussian noise and random dropout). [`augment`] chains them at
//! random from an [`AugmentConfig`]; with the same seeded RNG it gives the same output.
//!
//! # Conventions and rules
//! - Coordinates are pixel indices, as everywhere in mtgrasp: `x = 0` is the centre of the
//!   first column, so an image `W` wide spans `x` in `[0, W - 1]`. A horizontal flip maps
//!   `x` to `W - 1 - x`; a quarter turn clockwise (on screen, y down) maps `(x, y)` to
//!   `(H - 1 - y, x)` and adds `pi/2` to grasp angles; a rotation by `theta` about `c`
//!   maps `p` to `c + R(theta) (p - c)` and adds `theta` to grasp angles (positive = clockwise
//!   on screen, the geometry crate's convention).
//! - Grasp corners are transformed exactly (so the rebuilt rectangle keeps its width and
//!   height and its centre moves with the image). A grasp is **kept if its centre stays
//!   inside** the output (`0 <= cx <= W - 1`, same for y); its corners may stick out.
//! - A box is transformed as the enclosing box of its four transformed corners, then
//!   **clipped** to the output; it is kept if the clipped box keeps at least
//!   [`LabelRules::min_box_visible`] of the transformed box's area (VOC "+1" pixel areas).
//! - When an object is dropped, its grasps are dropped too and the ids of dropped objects
//!   are removed from the other objects' `parents` / `children`.
//! - Pixels that come from outside the source: a crop fills them with
//!   [`LabelRules::fill_rgb`] and depth 0 ("no reading"); a rotation mirrors the image at
//!   its border (like GG-CNN's `skimage.transform.rotate(mode='symmetric')`).
//! - Depth is resampled by nearest neighbour so that holes stay holes and no depth is
//!   invented across object edges.
//!
//! # Files of this module
//! - `labels.rs`: [`LabelRules`] and how labels follow a transform;
//! - `geometric.rs`: flips, quarter turns and small rotations;
//! - `crop.rs`: crop windows and crops;
//! - `colour.rs`: colour jitter;
//! - `depth.rs`: depth noise;
//! - this file: [`Labelled`], [`AugmentConfig`] and the random pipeline [`augment`].

mod colour;
mod crop;
mod depth;
mod geometric;
mod labels;
#[cfg(test)]
mod test_util;

pub use colour::{ColourChange, ColourJitter, apply_colour, colour_jitter};
pub use crop::{CropWindow, crop, crop_around_labels, crop_window_at, label_centre};
pub use depth::depth_noise;
pub use geometric::{flip_horizontal, flip_vertical, rotate_about, rotate90};
pub use labels::LabelRules;

use crate::image_io::{DepthImage, RgbImage};
use crate::{DataError, GraspAnn, ObjectAnn, Sample};
use mtgrasp_geometry::Point;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// An image with its labels, the unit every augmentation works on.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// The colour image.
    pub rgb: RgbImage,
    /// Depth in metres, same size as `rgb`, when the sample has one.
    pub depth: Option<DepthImage>,
    /// Objects (boxes in this image's pixels).
    pub objects: Vec<ObjectAnn>,
    /// Grasp rectangles (corners in this image's pixels).
    pub grasps: Vec<GraspAnn>,
}

impl Labelled {
    /// Loads a sample's image (and depth, when it has one) with its labels.
    pub fn load(sample: &Sample) -> Result<Self, DataError> {
        let rgb = crate::image_io::load_network_rgb(&sample.image_path)?;
        let depth = match &sample.depth_path {
            Some(p) => Some(crate::image_io::load_depth(p)?),
            None => None,
        };
        Self::new(sample, rgb, depth)
    }

    /// A labelled image from a sample's labels and pixels already in memory. The depth
    /// must have the image's size (an error naming the depth file otherwise).
    pub fn new(
        sample: &Sample,
        rgb: RgbImage,
        depth: Option<DepthImage>,
    ) -> Result<Self, DataError> {
        if let Some(d) = &depth {
            let where_ = sample
                .depth_path
                .clone()
                .unwrap_or_else(|| sample.image_path.clone());
            d.check_shape().map_err(|m| DataError::file(&where_, m))?;
            if (d.width, d.height) != rgb.dimensions() {
                return Err(DataError::file(
                    &where_,
                    format!(
                        "depth is {}x{} but the image is {}x{}",
                        d.width,
                        d.height,
                        rgb.width(),
                        rgb.height()
                    ),
                ));
            }
        }
        Ok(Self {
            rgb,
            depth,
            objects: sample.objects.clone(),
            grasps: sample.grasps.clone(),
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.rgb.width()
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.rgb.height()
    }
}

/// A uniform draw in `[lo, hi)`, never panicking (NaN bounds give NaN).
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// Largest crop side [`AugmentConfig::validate`] accepts, pixels.
pub const MAX_CROP: u32 = 16384;

/// The random augmentation pipeline of [`augment`], with documented defaults (the
/// training config embeds it; every field may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Output patch `[width, height]` cut around the labels; `None` keeps the whole image.
    /// The paper crops Cornell to 360x360.
    pub crop: Option<[u32; 2]>,
    /// Largest random shift of the crop centre, pixels per axis (uniform).
    pub crop_jitter: f64,
    /// Probability of a horizontal flip.
    pub flip_horizontal: f64,
    /// Probability of a vertical flip.
    pub flip_vertical: f64,
    /// Turn by a random number (0..=3) of quarter turns. With a non-square output the
    /// width and height swap on odd turns.
    pub rotate90: bool,
    /// Largest small rotation, degrees (uniform in `[-m, m]`), about the patch centre.
    pub max_rotation_deg: f64,
    /// Colour jitter ranges.
    #[serde(alias = "color")]
    pub colour: ColourJitter,
    /// Depth Gaussian noise, metres (standard deviation).
    pub depth_noise_m: f64,
    /// Probability that a depth reading is dropped (set to 0).
    pub depth_dropout: f64,
    /// Border rules for labels and fill colour.
    pub labels: LabelRules,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            crop: None,
            crop_jitter: 0.0,
            flip_horizontal: 0.5,
            flip_vertical: 0.5,
            rotate90: true,
            max_rotation_deg: 15.0,
            colour: ColourJitter::default(),
            depth_noise_m: 0.005,
            depth_dropout: 0.005,
            labels: LabelRules::default(),
        }
    }
}

impl AugmentConfig {
    /// A pipeline that changes nothing (no crop, no flip, no rotation, no noise).
    pub fn none() -> Self {
        Self {
            crop: None,
            crop_jitter: 0.0,
            flip_horizontal: 0.0,
            flip_vertical: 0.0,
            rotate90: false,
            max_rotation_deg: 0.0,
            colour: ColourJitter {
                brightness: 0.0,
                contrast: 0.0,
                saturation: 0.0,
                hue: 0.0,
            },
            depth_noise_m: 0.0,
            depth_dropout: 0.0,
            labels: LabelRules::default(),
        }
    }

    /// Checks every value (finite, probabilities in 0..=1, hue <= 0.5, crop sides in
    /// `1..=MAX_CROP`);
    /// the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let non_neg = [
            ("crop_jitter", self.crop_jitter),
            ("max_rotation_deg", self.max_rotation_deg),
            ("colour.brightness", self.colour.brightness),
            ("colour.contrast", self.colour.contrast),
            ("colour.saturation", self.colour.saturation),
            ("colour.hue", self.colour.hue),
            ("depth_noise_m", self.depth_noise_m),
        ];
        for (name, v) in non_neg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "augment.{name} must be a finite number >= 0, got {v}"
                ));
            }
        }
        let probs = [
            ("flip_horizontal", self.flip_horizontal),
            ("flip_vertical", self.flip_vertical),
            ("depth_dropout", self.depth_dropout),
            ("labels.min_box_visible", self.labels.min_box_visible),
        ];
        for (name, v) in probs {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("augment.{name} must be in [0, 1], got {v}"));
            }
        }
        if self.colour.hue > 0.5 {
            return Err(format!(
                "augment.colour.hue must be <= 0.5 turn, got {}",
                self.colour.hue
            ));
        }
        if let Some([w, h]) = self.crop
            && (w == 0 || h == 0 || w > MAX_CROP || h > MAX_CROP)
        {
            return Err(format!(
                "augment.crop must be between 1 and {MAX_CROP} pixels, got [{w}, {h}]"
            ));
        }
        Ok(())
    }
}

/// One random augmentation of `l` (see [`AugmentConfig`]), in this order: choose the crop
/// window around the labels (with jitter), rotate the full image by a small random angle
/// about the window centre (so no mirrored border enters the patch when the image is
/// large enough), crop, flip horizontally / vertically, quarter turns, colour jitter,
/// depth noise. Every random parameter is drawn in that order whether or not it is used,
/// so one RNG seed gives one augmentation. Errors on an invalid config.
pub fn augment<R: Rng + ?Sized>(
    l: &Labelled,
    cfg: &AugmentConfig,
    rng: &mut R,
) -> Result<Labelled, String> {
    cfg.validate()?;
    let jitter = (uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0));
    let angle = uniform(rng, -1.0, 1.0) * cfg.max_rotation_deg.to_radians();
    let hflip = rng.random::<f64>() < cfg.flip_horizontal;
    let vflip = rng.random::<f64>() < cfg.flip_vertical;
    let turns = rng.random_range(0..4u32);
    let colour = cfg.colour.draw(rng);

    let window = cfg.crop.map(|[w, h]| {
        let mut c = label_centre(l);
        c.x += jitter.0 * cfg.crop_jitter;
        c.y += jitter.1 * cfg.crop_jitter;
        crop_window_at(l, c, w, h)
    });
    let mut out = if angle != 0.0 {
        let centre = window.map(|w| w.centre()).unwrap_or_else(|| {
            Point::new(
                (f64::from(l.width()) - 1.0) / 2.0,
                (f64::from(l.height()) - 1.0) / 2.0,
            )
        });
        rotate_about(l, angle, centre, &cfg.labels)
    } else {
        l.clone()
    };
    if let Some(w) = window {
        out = crop(&out, w, &cfg.labels);
    }
    if hflip {
        out = flip_horizontal(&out);
    }
    if vflip {
        out = flip_vertical(&out);
    }
    if cfg.rotate90 && turns != 0 {
        out = rotate90(&out, turns);
    }
    apply_colour(&mut out.rgb, &colour);
    if let Some(d) = &mut out.depth {
        depth_noise(d, cfg.depth_noise_m, cfg.depth_dropout, rng);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::test_util::{boxes_inside, scene};
    use super::*;
    use mtgrasp_geometry::GraspRect;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::BTreeSet;

    #[test]
    fn augment_is_deterministic_and_validated() {
        let l = scene(64, 48, &[GraspRect::new(30.0, 20.0, 10.0, 4.0, 0.4)]);
        let cfg = AugmentConfig {
            crop: Some([32, 32]),
            crop_jitter: 5.0,
            ..AugmentConfig::default()
        };
        let a = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let b = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.rgb.dimensions(), (32, 32));
        assert!(boxes_inside(&a));
        let none = augment(
            &l,
            &AugmentConfig::none(),
            &mut ChaCha8Rng::seed_from_u64(9),
        )
        .unwrap();
        assert_eq!(none, l);
        let bad = AugmentConfig {
            flip_vertical: 1.5,
            ..AugmentConfig::default()
        };
        assert!(
            augment(&l, &bad, &mut ChaCha8Rng::seed_from_u64(9))
                .unwrap_err()
                .contains("flip_vertical")
        );
        let bad = AugmentConfig {
            max_rotation_deg: f64::NAN,
            ..AugmentConfig::default()
        };
        assert!(bad.validate().is_err());
        let parsed: AugmentConfig =
            serde_json::from_str(r#"{"crop": [360, 360], "colour": {"hue": 0.1}}"#).unwrap();
        assert_eq!(parsed.crop, Some([360, 360]));
        assert_eq!(parsed.colour.brightness, 0.2);
        assert!(serde_json::from_str::<AugmentConfig>(r#"{"flip": 1}"#).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn random_pipeline_keeps_labels_consistent(seed in any::<u64>(), crop in prop::option::of((8u32..64, 8u32..64))) {
            let l = scene(48, 36, &[GraspRect::new(20.0, 15.0, 8.0, 3.0, 0.2), GraspRect::new(35.0, 25.0, 6.0, 3.0, 1.2)]);
            let cfg = AugmentConfig { crop: crop.map(|(w, h)| [w, h]), crop_jitter: 10.0, ..AugmentConfig::default() };
            let a = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            prop_assert!(boxes_inside(&a));
            let d = a.depth.as_ref().unwrap();
            prop_assert_eq!((d.width, d.height), a.rgb.dimensions());
            let ids: BTreeSet<u32> = a.objects.iter().map(|o| o.index).collect();
            for g in &a.grasps {
                prop_assert!(g.object.is_some_and(|i| ids.contains(&i)));
                let r = g.rect().unwrap();
                prop_assert!(r.cx >= 0.0 && r.cy >= 0.0 && r.cx <= f64::from(a.width()) - 1.0 && r.cy <= f64::from(a.height()) - 1.0);
            }
            for o in &a.objects {
                prop_assert!(o.parents.iter().chain(&o.children).all(|i| ids.contains(i)));
            }
        }
    }
}
