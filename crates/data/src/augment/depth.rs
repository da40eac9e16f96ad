//! Depth noise: Gaussian noise and random dropout (pixels only).

use crate::image_io::DepthImage;
use rand::{Rng, RngExt};

/// A standard normal draw (Box-Muller).
fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Depth noise in place: every reading gets Gaussian noise of `sigma` metres, and with
/// probability `dropout` becomes a hole (0). Holes stay holes. Per pixel, in row-major
/// order: one dropout draw, then (if kept and `sigma > 0`) two draws for the noise.
pub fn depth_noise<R: Rng + ?Sized>(depth: &mut DepthImage, sigma: f64, dropout: f64, rng: &mut R) {
    let sigma = if sigma.is_finite() { sigma.abs() } else { 0.0 };
    let dropout = if dropout.is_finite() {
        dropout.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for v in &mut depth.data {
        if !DepthImage::is_reading(*v) {
            continue;
        }
        if dropout > 0.0 && rng.random::<f64>() < dropout {
            *v = 0.0;
            continue;
        }
        if sigma > 0.0 {
            *v = (f64::from(*v) + sigma * normal(rng)) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn depth_noise_keeps_holes() {
        let mut d = DepthImage::from_vec(100, 100, vec![1.0; 10_000]).unwrap();
        d.data[0] = 0.0;
        d.data[1] = f32::NAN;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        depth_noise(&mut d, 0.01, 0.1, &mut rng);
        assert_eq!(d.data[0], 0.0);
        assert!(d.data[1].is_nan());
        let holes = d.hole_count();
        assert!((800..1200).contains(&holes), "about 10% dropped: {holes}");
        let kept: Vec<f32> = d
            .data
            .iter()
            .copied()
            .filter(|v| DepthImage::is_reading(*v))
            .collect();
        let mean = kept.iter().sum::<f32>() / kept.len() as f32;
        let sd = (kept.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / kept.len() as f32).sqrt();
        assert!(
            (mean - 1.0).abs() < 0.001 && (sd - 0.01).abs() < 0.001,
            "{mean} {sd}"
        );
    }
}
