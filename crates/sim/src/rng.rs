//! Reproducible randomness: one ChaCha8 stream per pile, hashed noise per pixel.
//!
//! Nothing here depends on the order in which piles or pixels are visited, so the output is
//! the same on any number of threads: a pile's generator is seeded from `(seed, pile,
//! attempt)` only, and per-pixel noise is a pure hash of `(seed, pile, pixel, stream)`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// SplitMix64 finaliser: a cheap, well-mixed 64-bit hash of one word.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of several words (order matters).
#[inline]
pub fn hash_words(words: &[u64]) -> u64 {
    let mut h = 0x243F_6A88_85A3_08D3u64;
    for &w in words {
        h = mix64(h ^ w);
    }
    h
}

/// The generator of one attempt at one pile. `purpose` separates independent streams of
/// the same pile (e.g. the object models of a Cornell object and its pose).
pub fn pile_rng(seed: u64, pile: u64, attempt: u32, purpose: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(hash_words(&[seed, pile, attempt as u64, purpose]))
}

/// Per-pixel noise source for one rendered pile: a pure function of the pixel, so that
/// parallel or reordered loops give the same image.
#[derive(Debug, Clone, Copy)]
pub struct PixelNoise {
    key: u64,
}

impl PixelNoise {
    /// Noise for pile `pile` of a run with seed `seed`, stream `stream` (RGB, depth, ...).
    pub fn new(seed: u64, pile: u64, attempt: u32, stream: u64) -> Self {
        Self {
            key: hash_words(&[seed, pile, attempt as u64, stream, 0x5EED]),
        }
    }

    /// 64 random bits for pixel `index`.
    #[inline]
    pub fn bits(&self, index: u64) -> u64 {
        mix64(self.key ^ index.wrapping_mul(0xD6E8_FEB8_6659_FD93))
    }

    /// A uniform number in `[0, 1)` for pixel `index`.
    #[inline]
    pub fn uniform(&self, index: u64) -> f32 {
        unit_from_bits(self.bits(index) >> 40)
    }

    /// Three approximately standard-normal numbers for pixel `index` (Irwin-Hall sums of
    /// uniforms: mean 0, variance 1, tails cut at about 3.5 sigma), one per colour channel.
    #[inline]
    pub fn normal3(&self, index: u64) -> [f32; 3] {
        let a = self.bits(index);
        let b = mix64(a ^ 0xA5A5_5A5A_1234_5678);
        let c = mix64(b ^ 0x0F1E_2D3C_4B5A_6978);
        let n = |lo: u64, hi: u64| {
            // Sum of four 16-bit uniforms: mean 2, variance 4/12.
            let s = ((lo & 0xFFFF) + ((lo >> 16) & 0xFFFF) + (hi & 0xFFFF) + ((hi >> 16) & 0xFFFF))
                as f32
                / 65536.0;
            (s - 2.0) * 1.732_050_8
        };
        [n(a, a >> 32), n(b, b >> 32), n(c, c >> 32)]
    }

    /// One approximately standard-normal number for pixel `index`.
    #[inline]
    pub fn normal(&self, index: u64) -> f32 {
        self.normal3(index)[0]
    }
}

/// A uniform `[0, 1)` value from the low 24 bits of `bits`.
#[inline]
fn unit_from_bits(bits: u64) -> f32 {
    (bits & 0xFF_FFFF) as f32 / 16_777_216.0
}

/// `x.floor()` without a libm call (the baseline x86-64 target has no rounding
/// instruction, and this runs several times per pixel).
#[inline]
pub fn fast_floor(x: f32) -> f32 {
    if x.is_nan() || x.abs() >= 8_388_608.0 {
        return x.floor(); // already integral (or NaN/infinite)
    }
    let t = x as i32 as f32;
    if t > x { t - 1.0 } else { t }
}

/// Smooth 3-D value noise in about `[-1, 1]` (trilinear interpolation of hashed lattice
/// values with a smoothstep), used for procedural textures.
pub fn value_noise(key: u64, p: [f32; 3]) -> f32 {
    let fl = [fast_floor(p[0]), fast_floor(p[1]), fast_floor(p[2])];
    let f = [p[0] - fl[0], p[1] - fl[1], p[2] - fl[2]];
    let s = [smooth(f[0]), smooth(f[1]), smooth(f[2])];
    let (ix, iy, iz) = (
        fl[0] as i64 as u64,
        fl[1] as i64 as u64,
        fl[2] as i64 as u64,
    );
    // One multiply-xor-shift hash per lattice corner (this runs for most pixels).
    let lattice = |dx: u64, dy: u64, dz: u64| -> f32 {
        let h = mix64(
            key ^ ix.wrapping_add(dx).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ iy.wrapping_add(dy).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
                ^ iz.wrapping_add(dz).wrapping_mul(0x1656_67B1_9E37_79F9),
        );
        unit_from_bits(h) * 2.0 - 1.0
    };
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(lattice(0, 0, 0), lattice(1, 0, 0), s[0]);
    let x10 = lerp(lattice(0, 1, 0), lattice(1, 1, 0), s[0]);
    let x01 = lerp(lattice(0, 0, 1), lattice(1, 0, 1), s[0]);
    let x11 = lerp(lattice(0, 1, 1), lattice(1, 1, 1), s[0]);
    lerp(lerp(x00, x10, s[1]), lerp(x01, x11, s[1]), s[2])
}

/// Smooth 2-D value noise in about `[-1, 1]` (bilinear, smoothstep), half the cost of
/// [`value_noise`]: used for the table, which covers most pixels.
pub fn value_noise2(key: u64, x: f32, y: f32) -> f32 {
    let (fx, fy) = (fast_floor(x), fast_floor(y));
    let (sx, sy) = (smooth(x - fx), smooth(y - fy));
    let (ix, iy) = (fx as i64 as u64, fy as i64 as u64);
    let lattice = |dx: u64, dy: u64| -> f32 {
        let h = mix64(
            key ^ ix.wrapping_add(dx).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ iy.wrapping_add(dy).wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
        );
        unit_from_bits(h) * 2.0 - 1.0
    };
    let a = lattice(0, 0) + (lattice(1, 0) - lattice(0, 0)) * sx;
    let b = lattice(0, 1) + (lattice(1, 1) - lattice(0, 1)) * sx;
    a + (b - a) * sy
}

/// Two octaves of [`value_noise`] (a little more detail for fabric, wood, skin).
pub fn fractal_noise(key: u64, p: [f32; 3]) -> f32 {
    0.66 * value_noise(key, p)
        + 0.34 * value_noise(key ^ 0x77, [p[0] * 2.7, p[1] * 2.7, p[2] * 2.7])
}

#[inline]
fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn pile_streams_are_reproducible_and_distinct() {
        let a: u64 = pile_rng(1, 7, 0, 0).random();
        let b: u64 = pile_rng(1, 7, 0, 0).random();
        let c: u64 = pile_rng(1, 8, 0, 0).random();
        let d: u64 = pile_rng(1, 7, 1, 0).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn pixel_noise_has_the_right_moments() {
        let n = PixelNoise::new(3, 4, 0, 1);
        let count = 200_000u64;
        let (mut s, mut s2, mut u) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..count {
            let v = n.normal3(i);
            for x in v {
                s += x as f64;
                s2 += (x as f64) * (x as f64);
            }
            u += n.uniform(i) as f64;
        }
        let m = s / (3 * count) as f64;
        let var = s2 / (3 * count) as f64 - m * m;
        assert!(m.abs() < 0.01, "mean {m}");
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
        assert!((u / count as f64 - 0.5).abs() < 0.01);
        // Pure function of the index.
        assert_eq!(n.bits(12345), PixelNoise::new(3, 4, 0, 1).bits(12345));
    }

    #[test]
    fn fast_floor_is_floor() {
        for x in [
            -3.5f32, -3.0, -0.1, -0.0, 0.0, 0.2, 1.0, 7.9, 1e7, -1e9, 3e9,
        ] {
            assert_eq!(fast_floor(x), x.floor(), "{x}");
        }
        assert!(fast_floor(f32::NAN).is_nan());
    }

    #[test]
    fn value_noise_is_bounded_and_continuous() {
        for i in 0..1000 {
            let p = [i as f32 * 0.013, i as f32 * 0.007 - 3.0, 0.5];
            let v = value_noise(9, p);
            assert!((-1.0..=1.0).contains(&v));
            let w = value_noise(9, [p[0] + 1e-4, p[1], p[2]]);
            assert!((v - w).abs() < 0.01);
        }
    }
}
