//! Colour jitter: brightness, contrast, saturation and hue (pixels only).

use super::uniform;
use crate::image_io::RgbImage;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Colour jitter amounts, each drawn uniformly in a range around "no change".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColourJitter {
    /// Brightness factor in `[1 - b, 1 + b]` (multiplies every channel).
    pub brightness: f64,
    /// Contrast factor in `[1 - c, 1 + c]` (about the image's mean grey).
    pub contrast: f64,
    /// Saturation factor in `[1 - s, 1 + s]` (about each pixel's grey).
    pub saturation: f64,
    /// Hue shift in `[-h, h]` turns of the colour wheel (`h <= 0.5`).
    pub hue: f64,
}

impl Default for ColourJitter {
    fn default() -> Self {
        Self {
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.02,
        }
    }
}

/// Concrete colour changes (the drawn values of a [`ColourJitter`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourChange {
    /// Brightness factor (1 = none).
    pub brightness: f64,
    /// Contrast factor (1 = none).
    pub contrast: f64,
    /// Saturation factor (1 = none).
    pub saturation: f64,
    /// Hue shift in turns (0 = none).
    pub hue: f64,
}

impl ColourChange {
    /// No change.
    pub const NONE: Self = Self {
        brightness: 1.0,
        contrast: 1.0,
        saturation: 1.0,
        hue: 0.0,
    };
}

impl ColourJitter {
    /// Draws concrete changes (4 draws, in the order of the fields).
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> ColourChange {
        let f = |rng: &mut R, a: f64| 1.0 + uniform(rng, -a, a);
        ColourChange {
            brightness: f(rng, self.brightness).max(0.0),
            contrast: f(rng, self.contrast).max(0.0),
            saturation: f(rng, self.saturation).max(0.0),
            hue: uniform(rng, -self.hue, self.hue),
        }
    }
}

fn luma(p: [f64; 3]) -> f64 {
    0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
}

fn rotate_hue(p: [f64; 3], turns: f64) -> [f64; 3] {
    let (r, g, b) = (p[0] / 255.0, p[1] / 255.0, p[2] / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    if delta <= 0.0 {
        return p;
    }
    let mut hue = if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    } / 6.0;
    hue = (hue + turns).rem_euclid(1.0);
    let (v, s) = (max, delta / max);
    let h6 = hue * 6.0;
    let sector = h6.floor();
    let f = h6 - sector;
    let (pp, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match sector as i32 {
        0 => (v, t, pp),
        1 => (q, v, pp),
        2 => (pp, v, t),
        3 => (pp, q, v),
        4 => (t, pp, v),
        _ => (v, pp, q),
    };
    [r * 255.0, g * 255.0, b * 255.0]
}

/// Applies concrete colour changes in place, in a fixed order: brightness, contrast,
/// saturation, hue (values clamped to 0..=255 after each step).
pub fn apply_colour(rgb: &mut RgbImage, change: &ColourChange) {
    if *change == ColourChange::NONE {
        return;
    }
    let clamp = |p: [f64; 3]| p.map(|v| v.clamp(0.0, 255.0));
    // brightness first, then the contrast pivot is the mean grey after brightness
    let n = f64::from(rgb.width()) * f64::from(rgb.height());
    let mean_grey = if n > 0.0 {
        rgb.pixels()
            .map(|p| luma(p.0.map(f64::from)) * change.brightness)
            .sum::<f64>()
            / n
    } else {
        0.0
    };
    let mean_grey = mean_grey.clamp(0.0, 255.0);
    for px in rgb.pixels_mut() {
        let mut p = clamp(px.0.map(|v| f64::from(v) * change.brightness));
        p = clamp(p.map(|v| mean_grey + change.contrast * (v - mean_grey)));
        let g = luma(p);
        p = clamp(p.map(|v| g + change.saturation * (v - g)));
        if change.hue != 0.0 {
            p = clamp(rotate_hue(p, change.hue));
        }
        px.0 = p.map(|v| v.round() as u8);
    }
}

/// Draws and applies colour jitter in place.
pub fn colour_jitter<R: Rng + ?Sized>(rgb: &mut RgbImage, jitter: &ColourJitter, rng: &mut R) {
    let change = jitter.draw(rng);
    apply_colour(rgb, &change);
}

#[cfg(test)]
mod tests {
    use super::super::test_util::scene;
    use super::*;
    use image::Rgb;

    #[test]
    fn colour_jitter_keeps_size_and_none_is_identity() {
        let l = scene(8, 8, &[]);
        let mut img = l.rgb.clone();
        apply_colour(&mut img, &ColourChange::NONE);
        assert_eq!(img, l.rgb);
        let mut grey = RgbImage::from_pixel(4, 4, Rgb([100, 100, 100]));
        apply_colour(
            &mut grey,
            &ColourChange {
                hue: 0.3,
                saturation: 2.0,
                ..ColourChange::NONE
            },
        );
        assert!(
            grey.pixels().all(|p| p.0 == [100, 100, 100]),
            "grey has no hue or saturation"
        );
        let mut red = RgbImage::from_pixel(1, 1, Rgb([255, 0, 0]));
        apply_colour(
            &mut red,
            &ColourChange {
                hue: 1.0 / 3.0,
                ..ColourChange::NONE
            },
        );
        assert_eq!(
            red.get_pixel(0, 0).0,
            [0, 255, 0],
            "a third of a turn takes red to green"
        );
        let mut bright = RgbImage::from_pixel(1, 1, Rgb([100, 50, 200]));
        apply_colour(
            &mut bright,
            &ColourChange {
                brightness: 2.0,
                ..ColourChange::NONE
            },
        );
        assert_eq!(bright.get_pixel(0, 0).0, [200, 100, 255]);
    }
}
