//! RGB-D rendering by ray casting, one ray per pixel.
//!
//! Each part's world bounding box is projected to the image and rays are cast only inside
//! that screen rectangle (a z-buffer keeps the nearest hit); every other pixel sees the
//! table, solved analytically as a plane hit. Per-pile work is single-threaded (piles
//! are rendered in parallel by the caller) and nothing is allocated per ray. All noise is
//! a hash of `(seed, pile, pixel)`, so the image does not depend on the thread count.

use crate::SimError;
use crate::camera::Camera;
use crate::placed::PlacedPile;
use crate::rng::PixelNoise;
use crate::texture::{Rgb, TableLook};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vec3;
use serde::{Deserialize, Serialize};

/// The light of one pile: a directional light plus ambient light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lighting {
    /// Unit vector from the pile towards the light (world frame).
    pub direction: [f32; 3],
    /// Strength of the directional light.
    pub intensity: f32,
    /// Strength of the ambient light.
    pub ambient: f32,
    /// Colour of the light (white balance), multiplies the albedo.
    pub tint: Rgb,
}

impl Lighting {
    /// A random light above the table.
    pub fn sample(rng: &mut ChaCha8Rng) -> Self {
        let elevation = rng.random_range(0.9f32..1.45);
        let azimuth = rng.random_range(0.0f32..std::f32::consts::TAU);
        let warm = rng.random_range(-0.06f32..0.06);
        Self {
            direction: [
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            ],
            intensity: rng.random_range(0.55..0.8),
            ambient: rng.random_range(0.3..0.45),
            tint: [1.0 + warm, 1.0, 1.0 - warm],
        }
    }
}

/// Sensor imperfections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Standard deviation of the colour noise, in units of full scale (1 = 255 levels).
    pub rgb_noise: f32,
    /// Brightness falloff towards the image corners (0 = none).
    pub vignetting: f32,
    /// Depth noise standard deviation at zero range, metres.
    pub depth_noise_base: f32,
    /// Depth noise growth with range: sigma = base + quadratic * z^2 (metres, z in metres).
    pub depth_noise_quadratic: f32,
    /// A depth jump larger than this between neighbours is an edge, metres.
    pub depth_edge_threshold: f32,
    /// Probability that a pixel on a depth edge has no depth reading.
    pub depth_edge_dropout: f32,
    /// Stereo baseline for occlusion holes beside near objects, metres (0 = none).
    pub stereo_baseline: f32,
    /// Probability of a random isolated hole.
    pub depth_speckle_dropout: f32,
    /// Nearest and farthest valid depth, metres.
    pub depth_range: [f32; 2],
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            rgb_noise: 0.012,
            vignetting: 0.12,
            depth_noise_base: 0.0005,
            depth_noise_quadratic: 0.0025,
            depth_edge_threshold: 0.008,
            depth_edge_dropout: 0.5,
            stereo_baseline: 0.03,
            depth_speckle_dropout: 0.002,
            depth_range: [0.1, 3.0],
        }
    }
}

impl SensorConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SimError> {
        let nonneg = [
            ("rgb noise", self.rgb_noise),
            ("vignetting", self.vignetting),
            ("depth noise", self.depth_noise_base),
            ("depth noise growth", self.depth_noise_quadratic),
            ("depth edge threshold", self.depth_edge_threshold),
            ("stereo baseline", self.stereo_baseline),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(format!("{name} must be >= 0, got {v}")));
            }
        }
        for (name, p) in [
            ("depth edge dropout", self.depth_edge_dropout),
            ("depth speckle dropout", self.depth_speckle_dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(SimError::invalid(format!(
                    "{name} must be a probability, got {p}"
                )));
            }
        }
        let [a, b] = self.depth_range;
        if !(a.is_finite() && b.is_finite() && a >= 0.0 && b > a) {
            return Err(SimError::invalid("depth range must be 0 <= near < far"));
        }
        Ok(())
    }
}

/// What the renderer needs beyond the geometry.
pub struct RenderInput<'a> {
    /// The camera.
    pub camera: &'a Camera,
    /// The light.
    pub lighting: &'a Lighting,
    /// The table's look.
    pub table: &'a TableLook,
    /// Sensor imperfections.
    pub sensor: &'a SensorConfig,
    /// Noise source for the colour image.
    pub rgb_noise: PixelNoise,
    /// Noise source for the depth image.
    pub depth_noise: PixelNoise,
}

/// Value of [`Frame::instance`] for pixels that see the table.
pub const TABLE: u16 = 0;

/// One rendered RGB-D frame with its exact labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Colour image, RGB8 row-major.
    pub rgb: Vec<u8>,
    /// Exact z-depth, metres, row-major.
    pub depth: Vec<f32>,
    /// What the sensor reports: noisy z-depth in metres, `0` where it has no reading.
    pub sensor_depth: Vec<f32>,
    /// Per pixel: [`TABLE`], or the index of the object seen plus one.
    pub instance: Vec<u16>,
    /// Unit surface normal (world frame) per pixel.
    pub normals: Vec<[f32; 3]>,
    /// Per object: pixels where it is the nearest surface.
    pub visible_pixels: Vec<u32>,
    /// Per object: pixels it would cover with nothing in front of it.
    pub footprint_pixels: Vec<u32>,
}

impl Frame {
    /// The fraction of object `i` that is visible (`0` when it projects to no pixel).
    pub fn visible_fraction(&self, i: usize) -> f32 {
        match self.footprint_pixels.get(i) {
            Some(&f) if f > 0 => self.visible_pixels[i] as f32 / f as f32,
            _ => 0.0,
        }
    }
}

const NO_PART: u32 = u32::MAX;

/// `x^n` for a small positive integer exponent by repeated squaring, inline (`powi` is a
/// library call on this target and runs for most pixels).
trait IntPow {
    fn int_pow(self, n: i32) -> Self;
}

impl IntPow for f32 {
    #[inline]
    fn int_pow(self, n: i32) -> f32 {
        let (mut base, mut n, mut acc) = (self, n.clamp(1, 256) as u32, 1.0f32);
        while n > 0 {
            if n & 1 == 1 {
                acc *= base;
            }
            base *= base;
            n >>= 1;
        }
        acc
    }
}

/// Renders a placed pile.
pub fn render(pile: &PlacedPile, input: &RenderInput) -> Frame {
    let cam = input.camera;
    let k = cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let n = w * h;
    let centre = cam.centre();
    let pix = cam.pixel_to_world_dir();
    let mut zbuf = vec![f32::INFINITY; n];
    let mut owner = vec![NO_PART; n];
    let mut stamp = vec![u16::MAX; n];
    let mut footprint = vec![0u32; pile.models.len()];

    // Pass 1: cast rays inside each part's screen rectangle.
    for (pi, part) in pile.parts.iter().enumerate() {
        let Some((x0, y0, x1, y1)) = screen_rect(cam, part.aabb) else {
            continue;
        };
        let lo = part.to_local(centre);
        let m = part.inv_rot * pix; // pixel (x, y, 1) -> part-frame ray direction
        let obj_stamp = part.object as u16;
        for y in y0..=y1 {
            let row_dir = m.y_axis * y as f32 + m.z_axis;
            let row = y * w;
            for x in x0..=x1 {
                let d = m.x_axis * x as f32 + row_dir;
                if let Some(t) = part.solid.ray_entry(lo, d, f32::MAX) {
                    let i = row + x;
                    if stamp[i] != obj_stamp {
                        stamp[i] = obj_stamp;
                        footprint[part.object] += 1;
                    }
                    if t < zbuf[i] {
                        zbuf[i] = t;
                        owner[i] = pi as u32;
                    }
                }
            }
        }
    }
    drop(stamp);

    // Pass 2: shade every pixel.
    let light = Vec3::from_array(input.lighting.direction).normalize_or(Vec3::Z);
    let lit = input.lighting;
    let sensor = input.sensor;
    let mut rgb = vec![0u8; n * 3];
    let mut normals = vec![[0.0f32, 0.0, 1.0]; n];
    let mut instance = vec![TABLE; n];
    let mut visible = vec![0u32; pile.models.len()];
    let mut dropout_p = vec![0.0f32; n];
    let inv_half_diag2 = 4.0 / (w as f32 * w as f32 + h as f32 * h as f32);
    let (table_spec, table_shin) = input.table.specular();
    let shadows = ShadowCaster::new(pile, light);
    for y in 0..h {
        let row_dir = pix.y_axis * y as f32 + pix.z_axis;
        let dy2 = (y as f32 - k.cy()).powi(2);
        for x in 0..w {
            let i = y * w + x;
            let d = pix.x_axis * x as f32 + row_dir;
            let (albedo, nrm, spec_k, shin) = if owner[i] == NO_PART {
                let t = if d.z < -1e-9 {
                    -centre.z / d.z
                } else {
                    f32::INFINITY
                };
                zbuf[i] = t;
                let p = centre + d * t;
                (
                    input.table.albedo(p.x, p.y),
                    Vec3::Z,
                    table_spec,
                    table_shin,
                )
            } else {
                let part = &pile.parts[owner[i] as usize];
                let lo = part.to_local(centre);
                let ld = part.inv_rot * d;
                let lp = lo + ld * zbuf[i];
                let ln = part.solid.normal_at(lp);
                let model = &pile.models[part.object];
                let mat = &model.materials[part.material as usize];
                instance[i] = part.object as u16 + 1;
                visible[part.object] += 1;
                dropout_p[i] = mat.depth_dropout;
                let nw = part.rot * ln;
                normals[i] = nw.to_array();
                (mat.albedo(lp, ln), nw, mat.specular, mat.shininess as i32)
            };
            let mut diffuse = nrm.dot(light).max(0.0);
            if diffuse > 0.0 && shadows.blocked(centre + d * zbuf[i] + nrm * 5e-4) {
                diffuse = 0.0;
            }
            let spec = if spec_k > 1e-3 && diffuse > 0.0 {
                let view = (-d).normalize_or(Vec3::Z);
                let half = (light + view).normalize_or(Vec3::Z);
                spec_k * nrm.dot(half).max(0.0).int_pow(shin) * lit.intensity
            } else {
                0.0
            };
            let r2 = ((x as f32 - k.cx()).powi(2) + dy2) * inv_half_diag2;
            let vig = 1.0 - sensor.vignetting * r2;
            let shade = lit.ambient + lit.intensity * diffuse;
            let noise = input.rgb_noise.normal3(i as u64);
            for c in 0..3 {
                let v =
                    (albedo[c] * shade * lit.tint[c] + spec) * vig + noise[c] * sensor.rgb_noise;
                rgb[i * 3 + c] = (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
        }
    }

    let sensor_depth = sensor_depth(&zbuf, &owner, &dropout_p, w, h, cam, input);
    Frame {
        width: k.width,
        height: k.height,
        rgb,
        depth: zbuf,
        sensor_depth,
        instance,
        normals,
        visible_pixels: visible,
        footprint_pixels: footprint,
    }
}

/// Hard shadows of a directional light: which parts could block the light to a point,
/// found by projecting each part's bounding box along the light onto the table plane.
struct ShadowCaster<'a> {
    pile: &'a PlacedPile<'a>,
    light: Vec3,
    /// Per part: its box's shadow on `z = 0` and its top.
    parts: Vec<ShadowBox>,
    /// Per object: the union of its parts' shadow boxes (a first, coarser test).
    objects: Vec<ShadowBox>,
    /// The union of everything.
    all: ShadowBox,
}

/// A shadow's bounding box on the table plane and the top of what casts it.
#[derive(Clone, Copy)]
struct ShadowBox {
    min: [f32; 2],
    max: [f32; 2],
    top: f32,
}

impl ShadowBox {
    const EMPTY: Self = Self {
        min: [f32::MAX; 2],
        max: [f32::MIN; 2],
        top: f32::MIN,
    };

    fn union(self, o: Self) -> Self {
        Self {
            min: [self.min[0].min(o.min[0]), self.min[1].min(o.min[1])],
            max: [self.max[0].max(o.max[0]), self.max[1].max(o.max[1])],
            top: self.top.max(o.top),
        }
    }

    /// Whether a light ray through table point `q` may hit the caster above height `z`.
    #[inline]
    fn may_block(&self, q: Vec3, z: f32) -> bool {
        self.top > z
            && q.x >= self.min[0]
            && q.x <= self.max[0]
            && q.y >= self.min[1]
            && q.y <= self.max[1]
    }
}

impl<'a> ShadowCaster<'a> {
    fn new(pile: &'a PlacedPile<'a>, light: Vec3) -> Self {
        let mut parts = Vec::with_capacity(pile.parts.len());
        if light.z > 0.05 {
            // (With grazing light there are no shadows rather than endless ones.)
            for p in &pile.parts {
                let (lo, hi) = p.aabb;
                let mut b = ShadowBox {
                    top: hi.z,
                    ..ShadowBox::EMPTY
                };
                for i in 0..8 {
                    let c = Vec3::new(
                        if i & 1 == 0 { lo.x } else { hi.x },
                        if i & 2 == 0 { lo.y } else { hi.y },
                        if i & 4 == 0 { lo.z } else { hi.z },
                    );
                    let q = c - light * (c.z / light.z);
                    b.min = [b.min[0].min(q.x), b.min[1].min(q.y)];
                    b.max = [b.max[0].max(q.x), b.max[1].max(q.y)];
                }
                parts.push(b);
            }
        }
        let objects: Vec<ShadowBox> = if parts.is_empty() {
            Vec::new()
        } else {
            pile.part_ranges
                .iter()
                .map(|r| {
                    parts[r.clone()]
                        .iter()
                        .fold(ShadowBox::EMPTY, |a, b| a.union(*b))
                })
                .collect()
        };
        let all = objects.iter().fold(ShadowBox::EMPTY, |a, b| a.union(*b));
        Self {
            pile,
            light,
            parts,
            objects,
            all,
        }
    }

    /// Whether the light is blocked on its way to world point `p`.
    #[inline]
    fn blocked(&self, p: Vec3) -> bool {
        // Where the light ray through p meets the table plane.
        let q = p - self.light * (p.z / self.light.z);
        if !self.all.may_block(q, p.z) {
            return false;
        }
        for (o, ob) in self.objects.iter().enumerate() {
            if !ob.may_block(q, p.z) {
                continue;
            }
            for k in self.pile.part_ranges[o].clone() {
                if !self.parts[k].may_block(q, p.z) {
                    continue;
                }
                let part = &self.pile.parts[k];
                let lo = part.to_local(p);
                if part
                    .solid
                    .ray_entry(lo, part.inv_rot * self.light, f32::MAX)
                    .is_some_and(|t| t > 1e-4)
                {
                    return true;
                }
            }
        }
        false
    }
}

/// How many pixels see object `object` first: the same rays as [`render`], cast only
/// inside that object's screen rectangle (a cheap visibility test before a full render).
pub fn visible_pixel_count(pile: &PlacedPile, cam: &Camera, object: usize) -> u32 {
    let mut rect: Option<(usize, usize, usize, usize)> = None;
    for p in pile.object_parts(object) {
        if let Some(r) = screen_rect(cam, p.aabb) {
            rect = Some(match rect {
                None => r,
                Some(q) => (q.0.min(r.0), q.1.min(r.1), q.2.max(r.2), q.3.max(r.3)),
            });
        }
    }
    let Some((x0, y0, x1, y1)) = rect else {
        return 0;
    };
    let centre = cam.centre();
    let pix = cam.pixel_to_world_dir();
    // Only parts whose own rectangle overlaps the object's can hide it.
    let parts: Vec<_> = pile
        .parts
        .iter()
        .filter(|p| {
            screen_rect(cam, p.aabb)
                .is_some_and(|r| r.0 <= x1 && r.2 >= x0 && r.1 <= y1 && r.3 >= y0)
        })
        .map(|p| (p, p.to_local(centre), p.inv_rot * pix))
        .collect();
    let mut count = 0;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (px, py) = (x as f32, y as f32);
            let mut best = (f32::INFINITY, usize::MAX);
            for (p, lo, m) in &parts {
                let d = m.x_axis * px + m.y_axis * py + m.z_axis;
                if let Some(t) = p.solid.ray_entry(*lo, d, best.0)
                    && t < best.0
                {
                    best = (t, p.object);
                }
            }
            count += (best.1 == object) as u32;
        }
    }
    count
}

/// The pixel rectangle `(x0, y0, x1, y1)` (inclusive) covered by a world box, or `None`
/// when it is entirely outside the image. A box reaching behind the camera covers all.
fn screen_rect(cam: &Camera, (lo, hi): (Vec3, Vec3)) -> Option<(usize, usize, usize, usize)> {
    let k = cam.intrinsics;
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for i in 0..8 {
        let c = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        match cam.project(c) {
            Some((u, v, _)) => {
                x0 = x0.min(u);
                y0 = y0.min(v);
                x1 = x1.max(u);
                y1 = y1.max(v);
            }
            None => {
                x0 = f32::MIN;
                y0 = f32::MIN;
                x1 = f32::MAX;
                y1 = f32::MAX;
            }
        }
    }
    let (wm, hm) = (k.width as f32 - 1.0, k.height as f32 - 1.0);
    if x1 < 0.0 || y1 < 0.0 || x0 > wm || y0 > hm {
        return None;
    }
    // One pixel of margin: the box corners project exactly, pixel centres may not.
    let fx = |v: f32, m: f32| v.clamp(0.0, m) as usize;
    Some((
        fx((x0 - 1.0).floor(), wm),
        fx((y0 - 1.0).floor(), hm),
        fx((x1 + 1.0).ceil(), wm),
        fx((y1 + 1.0).ceil(), hm),
    ))
}

/// The sensor's depth: noise growing with range, holes on depth edges, stereo occlusion
/// holes beside near objects, holes on surfaces the sensor cannot see, random speckles.
fn sensor_depth(
    z: &[f32],
    owner: &[u32],
    material_dropout: &[f32],
    w: usize,
    h: usize,
    cam: &Camera,
    input: &RenderInput,
) -> Vec<f32> {
    let s = input.sensor;
    let noise = input.depth_noise;
    let mut out = vec![0.0f32; w * h];
    let fx = cam.intrinsics.fx();
    let [near, far] = s.depth_range;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let zi = z[i];
            if !(zi.is_finite() && zi >= near && zi <= far) {
                continue;
            }
            let u = noise.uniform(i as u64);
            // Edges: a neighbour much nearer or farther.
            let mut jump = 0.0f32;
            if x > 0 {
                jump = jump.max((zi - z[i - 1]).abs());
            }
            if x + 1 < w {
                jump = jump.max((zi - z[i + 1]).abs());
            }
            if y > 0 {
                jump = jump.max((zi - z[i - w]).abs());
            }
            if y + 1 < h {
                jump = jump.max((zi - z[i + w]).abs());
            }
            let hole = (jump > s.depth_edge_threshold && u < s.depth_edge_dropout)
                || (owner[i] != NO_PART
                    && noise.uniform(i as u64 ^ 0xABCD_0000_0000) < material_dropout[i])
                || noise.uniform(i as u64 ^ 0x1234_0000_0000) < s.depth_speckle_dropout;
            if hole {
                continue;
            }
            let sigma = s.depth_noise_base + s.depth_noise_quadratic * zi * zi;
            out[i] = zi + sigma * noise.normal(i as u64);
        }
    }
    // Stereo occlusion: the projector/second imager sits to the right, so background just
    // left of a nearer surface is not seen by both: a band whose width grows with the jump.
    if s.stereo_baseline > 0.0 {
        for y in 0..h {
            let row = &z[y * w..(y + 1) * w];
            for x in 0..w.saturating_sub(1) {
                let (zf, zn) = (row[x], row[x + 1]);
                if zf.is_finite() && zn.is_finite() && zf - zn > s.depth_edge_threshold {
                    let band = (s.stereo_baseline * fx * (zf - zn) / (zf * zn)).round() as usize;
                    let from = (x + 1).saturating_sub(band);
                    for xx in from..=x {
                        // Only background pixels are shadowed (the near surface stays).
                        if row[xx] - zn > s.depth_edge_threshold {
                            out[y * w + xx] = 0.0;
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use crate::library::ObjectModel;
    use crate::test_support::block_with;
    use crate::texture::Material;
    use rapier3d::math::Pose3;

    /// A box of one flat colour (no mottling).
    fn block(h: [f32; 3], colour: [f32; 3]) -> ObjectModel {
        block_with(h, Material::matte(colour, 1).mottled(0.0))
    }

    fn frame(models: &[ObjectModel], poses: &[Pose3], sensor: &SensorConfig) -> (Frame, Camera) {
        let cam = Camera::look_at(
            CameraModel::realsense_d435(160, 120),
            Vec3::new(0.0, 0.0, 0.5),
            Vec3::ZERO,
            0.0,
        );
        let pile = PlacedPile::new(models, poses).unwrap();
        let light = Lighting {
            direction: [0.3, 0.2, 0.93],
            intensity: 0.7,
            ambient: 0.3,
            tint: [1.0; 3],
        };
        let table = TableLook::Laminate {
            base: [0.8; 3],
            key: 3,
        };
        let input = RenderInput {
            camera: &cam,
            lighting: &light,
            table: &table,
            sensor,
            rgb_noise: PixelNoise::new(1, 2, 0, 1),
            depth_noise: PixelNoise::new(1, 2, 0, 2),
        };
        (render(&pile, &input), cam)
    }

    #[test]
    fn depth_ids_visibility_and_shadows_of_two_stacked_boxes() {
        let models = vec![
            block([0.05, 0.05, 0.02], [0.2, 0.6, 0.2]),
            block([0.02, 0.02, 0.01], [0.8, 0.1, 0.1]),
        ];
        let poses = vec![
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02)),
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.05)),
        ];
        let quiet = SensorConfig {
            depth_speckle_dropout: 0.0,
            ..SensorConfig::default()
        };
        let (f, cam) = frame(&models, &poses, &quiet);
        let (w, h) = (f.width as usize, f.height as usize);
        let centre = (h / 2) * w + w / 2;
        // The small box's top is 0.06 m high, 0.44 m from the camera.
        assert_eq!(f.instance[centre], 2);
        assert!((f.depth[centre] - 0.44).abs() < 1e-4, "{}", f.depth[centre]);
        assert_eq!(f.instance[0], TABLE);
        assert!((f.depth[0] - 0.5).abs() < 1e-3);
        // Straight down: normals up on the tops.
        assert!((f.normals[centre][2] - 1.0).abs() < 1e-5);
        // The small box hides part of the big one, nothing hides the small one.
        assert_eq!(f.visible_pixels[1], f.footprint_pixels[1]);
        assert!(f.visible_pixels[0] < f.footprint_pixels[0]);
        assert!(f.visible_fraction(0) > 0.7 && f.visible_fraction(0) < 0.95);
        let pile = PlacedPile::new(&models, &poses).unwrap();
        for o in 0..2 {
            assert_eq!(visible_pixel_count(&pile, &cam, o), f.visible_pixels[o]);
        }
        // The small box's projected size: 0.04 m at 0.44 m with fx = 153.75 px.
        let row: Vec<_> = (0..w)
            .filter(|&x| f.instance[(h / 2) * w + x] == 2)
            .collect();
        let expected = 0.04 * 153.75 / 0.44;
        assert!(
            (row.len() as f32 - expected).abs() <= 1.5,
            "{} vs {expected}",
            row.len()
        );
        // Sensor depth: close to the truth where read, holes on the box edges.
        let mut holes_on_edges = 0;
        for i in 0..w * h {
            let s = f.sensor_depth[i];
            if s > 0.0 {
                assert!((s - f.depth[i]).abs() < 0.01);
            } else if i % w > 0 && (f.depth[i] - f.depth[i - 1]).abs() > 0.008 {
                holes_on_edges += 1;
            }
        }
        assert!(holes_on_edges > 10);
        // The light comes from +x+y: the table just beyond the big box on the -x-y side is
        // in its shadow, darker than the table far away.
        let grey = |x: usize, y: usize| f.rgb[(y * w + x) * 3] as i32;
        let (bx, by, _) = cam.project(Vec3::new(-0.06, -0.06, 0.0)).unwrap();
        let (fx, fy, _) = cam.project(Vec3::new(0.15, 0.15, 0.0)).unwrap();
        assert!(
            grey(bx as usize, by as usize) + 40 < grey(fx as usize, fy as usize),
            "shadow {} lit {}",
            grey(bx as usize, by as usize),
            grey(fx as usize, fy as usize)
        );
    }

    #[test]
    fn integer_powers() {
        for n in [1, 2, 7, 12, 40, 256] {
            let x = 0.93f32;
            assert!((x.int_pow(n) - x.powi(n)).abs() < 1e-5 * x.powi(n).max(1e-3));
        }
    }

    #[test]
    fn an_object_outside_the_view_is_not_seen() {
        let models = vec![block([0.02, 0.02, 0.02], [0.5; 3])];
        let poses = vec![Pose3::from_translation(Vec3::new(2.0, 0.0, 0.02))];
        let (f, _) = frame(&models, &poses, &SensorConfig::default());
        assert_eq!(f.visible_pixels, vec![0]);
        assert_eq!(f.footprint_pixels, vec![0]);
        assert!(f.instance.iter().all(|&i| i == TABLE));
    }
}
