//! Procedural surface appearance: solid textures evaluated at a part-local point.
//!
//! Textures are functions of the 3-D point in the part's own frame (metres) and the local
//! surface normal, so no UV mapping is needed and the same part looks the same from any
//! pose. Colours are RGB in `[0, 1]` (display values; the renderer multiplies them by the
//! shading and quantises to 8 bits).

use crate::rng::{fractal_noise, hash_words, mix64, value_noise, value_noise2};
use rapier3d::math::Vec3;
use serde::{Deserialize, Serialize};

/// An RGB colour, components in `[0, 1]`.
pub type Rgb = [f32; 3];

/// How a surface looks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Base colour.
    pub base: Rgb,
    /// The pattern laid over the base colour.
    pub pattern: Pattern,
    /// Amplitude of a low-frequency mottling of the brightness (0 = none, 0.1 = +-10 %).
    pub mottle: f32,
    /// Specular strength (0 = matte, 1 = glossy plastic / metal).
    pub specular: f32,
    /// Blinn-Phong exponent of the highlight.
    pub shininess: f32,
    /// Extra probability that the depth sensor returns nothing on this surface (clear
    /// plastic, lenses, shiny metal).
    pub depth_dropout: f32,
    /// Key of the noise functions (varies the pattern between instances).
    pub key: u64,
}

impl Material {
    /// A matte material with a plain colour.
    pub fn matte(base: Rgb, key: u64) -> Self {
        Self {
            base,
            pattern: Pattern::Plain,
            mottle: 0.04,
            specular: 0.0,
            shininess: 8.0,
            depth_dropout: 0.0,
            key,
        }
    }

    /// The same material with another pattern.
    pub fn with(mut self, pattern: Pattern) -> Self {
        self.pattern = pattern;
        self
    }

    /// The same material with this specular strength and exponent.
    pub fn glossy(mut self, specular: f32, shininess: f32) -> Self {
        self.specular = specular;
        self.shininess = shininess;
        self
    }

    /// The same material with this brightness mottling.
    pub fn mottled(mut self, amount: f32) -> Self {
        self.mottle = amount;
        self
    }

    /// The same material with this depth dropout probability.
    pub fn dropout(mut self, p: f32) -> Self {
        self.depth_dropout = p;
        self
    }

    /// The albedo at part-local point `p` (metres) with local normal `n`.
    pub fn albedo(&self, p: Vec3, n: Vec3) -> Rgb {
        let mut c = self.pattern.colour(self.base, p, n, self.key);
        if self.mottle > 0.0 {
            let m = 1.0 + self.mottle * value_noise(self.key ^ 0xC0FFEE, (p * 40.0).to_array());
            c = scale(c, m);
        }
        c
    }
}

/// A pattern over a base colour. Axes are part-local (`0` = x, `1` = y, `2` = z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Pattern {
    /// Just the base colour.
    Plain,
    /// Blotchy mix of the base colour and `colour` (fruit skin, leather, cardboard).
    Noise {
        /// Second colour.
        colour: Rgb,
        /// Features per metre.
        frequency: f32,
        /// How much of the second colour shows (0..1).
        amount: f32,
    },
    /// Parallel bands of `colour` across `axis`.
    Stripes {
        /// Stripe colour.
        colour: Rgb,
        /// Axis the stripes repeat along.
        axis: u8,
        /// Repeat length, metres.
        period: f32,
        /// Fraction of each period in `colour`.
        duty: f32,
    },
    /// Small dark spots (banana, apple lenticels).
    Speckles {
        /// Spot colour.
        colour: Rgb,
        /// Spots per metre (lattice frequency).
        frequency: f32,
        /// Fraction of the surface covered (0..1).
        density: f32,
    },
    /// A band `from..to` (metres along `axis`) in `colour`, optionally printed with
    /// text-like marks in `ink` (labels on bottles, cans, tubes).
    Band {
        /// Band colour.
        colour: Rgb,
        /// Axis the band spans.
        axis: u8,
        /// Start, metres.
        from: f32,
        /// End, metres.
        to: f32,
        /// Colour of the text-like marks, if any.
        ink: Option<Rgb>,
    },
    /// A patchwork of printed colour blocks with text lines (boxes, cards).
    Print {
        /// Palette of the blocks.
        colours: Vec<Rgb>,
        /// Block size, metres.
        block: f32,
        /// Colour of the text-like marks.
        ink: Rgb,
    },
    /// Different colours on the faces whose normal points along `+axis` ("top": screens,
    /// dials, lids) and on the faces across it ("sides": page edges).
    Faces {
        /// The local axis of the top face.
        axis: u8,
        /// Colour of the top face, if different.
        top: Option<Rgb>,
        /// Colour of the side faces, if different.
        sides: Option<Rgb>,
    },
    /// Ruled lines (paper, notebooks): thin lines of `colour` every `period` along `axis`.
    Ruled {
        /// Line colour.
        colour: Rgb,
        /// Axis the lines repeat along.
        axis: u8,
        /// Line spacing, metres.
        period: f32,
    },
    /// Buttons or dots on a grid on the `+axis` face (remote controls).
    Grid {
        /// Dot colour.
        colour: Rgb,
        /// The local axis of the face carrying the dots.
        axis: u8,
        /// Grid spacing, metres.
        period: f32,
        /// Dot radius as a fraction of the spacing.
        radius: f32,
    },
    /// Woven fabric: fine crossing threads in `colour` (towels).
    Weave {
        /// Thread colour.
        colour: Rgb,
        /// Thread spacing, metres.
        period: f32,
    },
    /// Wood grain with `colour` as the dark rings (table tops, handles).
    Wood {
        /// Ring colour.
        colour: Rgb,
        /// Rings per metre.
        frequency: f32,
    },
    /// A coloured rim at radius `> inner` (metres) from the local `axis` (lens frames, dials).
    Rim {
        /// Rim colour.
        colour: Rgb,
        /// The local axis the radius is measured from.
        axis: u8,
        /// Inner radius of the rim, metres.
        inner: f32,
    },
}

impl Pattern {
    fn colour(&self, base: Rgb, p: Vec3, n: Vec3, key: u64) -> Rgb {
        match self {
            Pattern::Plain => base,
            Pattern::Noise {
                colour,
                frequency,
                amount,
            } => {
                let v = fractal_noise(key, (p * *frequency).to_array()) * 0.5 + 0.5;
                let w = ((v - (1.0 - amount)) / amount.max(1e-3)).clamp(0.0, 1.0);
                mix(base, *colour, w)
            }
            Pattern::Stripes {
                colour,
                axis,
                period,
                duty,
            } => {
                let u = fract01(axis_of(p, *axis) / period);
                if u < *duty { *colour } else { base }
            }
            Pattern::Speckles {
                colour,
                frequency,
                density,
            } => {
                let v = value_noise(key ^ 0x5BEC, (p * *frequency).to_array()) * 0.5 + 0.5;
                if v > 1.0 - density {
                    mix(
                        base,
                        *colour,
                        ((v - (1.0 - density)) / density.max(1e-3) * 2.0).min(1.0),
                    )
                } else {
                    base
                }
            }
            Pattern::Band {
                colour,
                axis,
                from,
                to,
                ink,
            } => {
                let u = axis_of(p, *axis);
                if u >= *from && u <= *to {
                    match ink {
                        Some(ink) if text_mark(key, p, *axis, 0.004) => *ink,
                        _ => *colour,
                    }
                } else {
                    base
                }
            }
            Pattern::Print {
                colours,
                block,
                ink,
            } => {
                if colours.is_empty() {
                    return base;
                }
                let cell = [
                    crate::rng::fast_floor(p.x / block) as i64 as u64,
                    crate::rng::fast_floor(p.y / block) as i64 as u64,
                    crate::rng::fast_floor(p.z / block) as i64 as u64,
                ];
                let h = hash_words(&[key, cell[0], cell[1], cell[2]]);
                let c = if h.is_multiple_of(3) {
                    base
                } else {
                    colours[(h >> 8) as usize % colours.len()]
                };
                if text_mark(key ^ 0x77, p, 2, 0.003) && (h >> 20).is_multiple_of(2) {
                    *ink
                } else {
                    c
                }
            }
            Pattern::Faces { axis, top, sides } => {
                let a = axis_of(n, *axis);
                if a > 0.7 {
                    top.unwrap_or(base)
                } else if a.abs() < 0.5 {
                    sides.unwrap_or(base)
                } else {
                    base
                }
            }
            Pattern::Ruled {
                colour,
                axis,
                period,
            } => {
                let u = fract01(axis_of(p, *axis) / period);
                if u < 0.12 {
                    mix(base, *colour, 0.8)
                } else {
                    base
                }
            }
            Pattern::Grid {
                colour,
                axis,
                period,
                radius,
            } => {
                if axis_of(n, *axis) < 0.7 {
                    return base;
                }
                let (u, v) = other_axes(p, *axis);
                let du = fract01(u / period) - 0.5;
                let dv = fract01(v / period) - 0.5;
                if du * du + dv * dv < radius * radius {
                    *colour
                } else {
                    base
                }
            }
            Pattern::Weave { colour, period } => {
                let s = ((p.x / period).sin() * (p.y / period).sin()).abs();
                let fuzz = value_noise(key, (p * 900.0).to_array()) * 0.15;
                mix(base, *colour, (s * 0.6 + fuzz).clamp(0.0, 1.0))
            }
            Pattern::Wood { colour, frequency } => {
                let warp = fractal_noise(key, [p.x * 6.0, p.y * 30.0, p.z * 6.0]) * 0.6;
                let ring = ((p.y * frequency + warp * 4.0).sin() * 0.5 + 0.5).powi(3);
                mix(base, *colour, ring * 0.7)
            }
            Pattern::Rim {
                colour,
                axis,
                inner,
            } => {
                let (u, v) = other_axes(p, *axis);
                if u * u + v * v > inner * inner {
                    *colour
                } else {
                    base
                }
            }
        }
    }
}

/// `x - floor(x)`, in `[0, 1]` (cheaper than `rem_euclid`, which calls `fmod`).
#[inline]
fn fract01(x: f32) -> f32 {
    x - crate::rng::fast_floor(x)
}

/// Whether a point falls on a text-like mark: rows of short random dashes.
fn text_mark(key: u64, p: Vec3, axis: u8, line: f32) -> bool {
    let (u, v) = other_axes(p, axis);
    let w = axis_of(p, axis);
    let row = crate::rng::fast_floor(w / line);
    if (row as i64).rem_euclid(2) == 1 {
        return false;
    }
    let frac = (w / line) - row;
    if !(0.15..0.85).contains(&frac) {
        return false;
    }
    let col = crate::rng::fast_floor((u + v) / (line * 0.6)) as i64 as u64;
    let h = hash_words(&[key, row as i64 as u64, col]);
    h % 5 < 3
}

#[inline]
fn axis_of(p: Vec3, axis: u8) -> f32 {
    match axis {
        0 => p.x,
        1 => p.y,
        _ => p.z,
    }
}

#[inline]
fn other_axes(p: Vec3, axis: u8) -> (f32, f32) {
    match axis {
        0 => (p.y, p.z),
        1 => (p.x, p.z),
        _ => (p.x, p.y),
    }
}

/// The table top's look, a function of the world point `(x, y)` on the plane `z = 0`
/// (cheap 2-D functions: the table covers most of every image).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum TableLook {
    /// Wood grain.
    Wood {
        /// Light wood colour.
        base: Rgb,
        /// Dark ring colour.
        ring: Rgb,
        /// Rings per metre.
        frequency: f32,
        /// Noise key.
        key: u64,
    },
    /// Light laminate with faint mottling (Cornell-like).
    Laminate {
        /// Colour.
        base: Rgb,
        /// Noise key.
        key: u64,
    },
    /// A dark mat with blotches.
    Mat {
        /// Colour.
        base: Rgb,
        /// Blotch colour.
        blotch: Rgb,
        /// Noise key.
        key: u64,
    },
    /// Woven cloth.
    Cloth {
        /// Colour.
        base: Rgb,
        /// Thread colour.
        thread: Rgb,
        /// Thread spacing, metres.
        period: f32,
        /// Noise key.
        key: u64,
    },
}

impl TableLook {
    /// The albedo at table point `(x, y)`, metres.
    pub fn albedo(&self, x: f32, y: f32) -> Rgb {
        match self {
            TableLook::Wood {
                base,
                ring,
                frequency,
                key,
            } => {
                let warp = value_noise2(*key, x * 8.0, y * 30.0);
                let u = fract01(y * frequency + warp * 3.0);
                // A sharp dark ring then a slow fade: triangle wave cubed.
                let tri = (2.0 * u - 1.0).abs();
                let t = tri * tri * tri * 0.45;
                mix(*base, *ring, t)
            }
            TableLook::Laminate { base, key } => {
                scale(*base, 1.0 + 0.03 * value_noise2(*key, x * 40.0, y * 40.0))
            }
            TableLook::Mat { base, blotch, key } => {
                let v = value_noise2(*key, x * 120.0, y * 120.0) * 0.5 + 0.5;
                mix(*base, *blotch, ((v - 0.6) * 2.5).clamp(0.0, 1.0))
            }
            TableLook::Cloth {
                base,
                thread,
                period,
                key,
            } => {
                let (u, v) = (fract01(x / period), fract01(y / period));
                let cell = |v: f32| crate::rng::fast_floor(v / period) as i64;
                let over = (cell(x) + cell(y)) & 1 == 0;
                let w = if over {
                    (2.0 * u - 1.0).abs()
                } else {
                    (2.0 * v - 1.0).abs()
                };
                let cell = mix64(
                    key ^ ((x * 2000.0) as i64 as u64).wrapping_mul(31)
                        ^ ((y * 2000.0) as i64 as u64).wrapping_mul(0x9E37),
                );
                let fuzz = (cell & 0xFF) as f32 / 255.0 * 0.15;
                mix(*base, *thread, (w * 0.6 + fuzz).min(1.0))
            }
        }
    }

    /// Specular strength and exponent.
    pub fn specular(&self) -> (f32, i32) {
        match self {
            TableLook::Wood { .. } => (0.12, 12),
            TableLook::Laminate { .. } => (0.08, 16),
            _ => (0.0, 1),
        }
    }
}

/// Linear blend of two colours (`t = 0` gives `a`).
#[inline]
pub fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// A colour scaled by `s`.
#[inline]
pub fn scale(a: Rgb, s: f32) -> Rgb {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_pattern_colours_the_top() {
        let m = Material::matte([0.5, 0.5, 0.5], 1)
            .mottled(0.0)
            .with(Pattern::Faces {
                axis: 2,
                top: Some([0.0, 0.0, 0.1]),
                sides: Some([1.0, 1.0, 1.0]),
            });
        assert_eq!(m.albedo(Vec3::ZERO, Vec3::Z), [0.0, 0.0, 0.1]);
        assert_eq!(m.albedo(Vec3::ZERO, Vec3::X), [1.0, 1.0, 1.0]);
        assert_eq!(m.albedo(Vec3::ZERO, -Vec3::Z), [0.5, 0.5, 0.5]);
    }

    #[test]
    fn stripes_repeat_and_patterns_stay_in_range() {
        let m = Material::matte([0.2, 0.2, 0.2], 3)
            .mottled(0.0)
            .with(Pattern::Stripes {
                colour: [0.9, 0.0, 0.0],
                axis: 0,
                period: 0.01,
                duty: 0.5,
            });
        assert_eq!(m.albedo(Vec3::new(0.002, 0.0, 0.0), Vec3::Z)[0], 0.9);
        assert_eq!(m.albedo(Vec3::new(0.007, 0.0, 0.0), Vec3::Z)[0], 0.2);
        assert_eq!(m.albedo(Vec3::new(0.012, 0.0, 0.0), Vec3::Z)[0], 0.9);
        let patterns = [
            Pattern::Noise {
                colour: [1.0; 3],
                frequency: 50.0,
                amount: 0.5,
            },
            Pattern::Wood {
                colour: [0.0; 3],
                frequency: 80.0,
            },
            Pattern::Weave {
                colour: [1.0; 3],
                period: 0.001,
            },
            Pattern::Print {
                colours: vec![[1.0, 0.0, 0.0]],
                block: 0.02,
                ink: [0.0; 3],
            },
        ];
        for pat in patterns {
            let m = Material::matte([0.5; 3], 9).with(pat);
            for i in 0..200 {
                let p = Vec3::new(i as f32 * 0.0013, -(i as f32) * 0.0007, 0.01);
                let c = m.albedo(p, Vec3::Z);
                assert!(c.iter().all(|v| (0.0..=1.2).contains(v)), "{c:?}");
            }
        }
    }
}
