//! Where the object is in a single-object depth image (Cornell layout): the foreground
//! in front of the table. Prediction has no labelled grasps to centre the Cornell crop
//! on, so it centres the crop on this instead.
//!
//! Written by hand (no crate does a robust surface fit plus connected components on a
//! depth image). The table is modelled as a smooth surface, a quadratic
//! `z = f(u, v)` in the pixel coordinates (it absorbs the perspective of a tilted camera
//! and the bending of range-based depth), fitted by least squares to the valid readings
//! of the central window (the middle [`WINDOW`] of each side, where Cornell puts the
//! table and the object) and refitted three times on the readings within a shrinking
//! band (5, 2, then 0.8 cm) around it, so that the object, walls and floor drop out. The
//! foreground is what lies at least [`MIN_HEIGHT_M`] in front of the surface, or differs
//! from the table's colour (the window's median colour) by more than [`COLOUR_DIFF`] in
//! some channel (thin objects such as glasses barely stand out in depth), on a grid of
//! every [`STEP`]-th pixel of the window. The object is the largest 8-connected component
//! that does not touch the window's border (what touches it is the scene around the
//! table), or the largest one when all touch it; its centre is the centre of its
//! bounding box.

use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::RgbImage;

/// Grid step, pixels: the fit and the components use every `STEP`-th pixel of every
/// `STEP`-th row (a 640x480 image: 160x120 samples).
pub const STEP: usize = 4;
/// The central window's share of each side of the image.
pub const WINDOW: f64 = 0.8;
/// Least height in front of the table surface of a foreground reading, metres (a remote
/// control lying flat stands about 1 cm out of the table in Cornell's depth).
pub const MIN_HEIGHT_M: f64 = 0.005;
/// Least difference from the table's colour of a foreground pixel, in some channel (0-255).
pub const COLOUR_DIFF: i32 = 48;
/// Least size of the object's component, grid samples (fewer: nothing found).
pub const MIN_SAMPLES: usize = 12;

/// The object found in front of the table: its bounding box in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Foreground {
    /// Left, top, right, bottom, pixels.
    pub bbox: [f64; 4],
    /// Grid samples in the component.
    pub samples: usize,
}

impl Foreground {
    /// The centre of the bounding box, pixels.
    pub fn centre(&self) -> (f64, f64) {
        (
            (self.bbox[0] + self.bbox[2]) / 2.0,
            (self.bbox[1] + self.bbox[3]) / 2.0,
        )
    }
}

/// The quadratic's terms at a point (coordinates scaled to about [-1, 1]).
fn terms(u: f64, v: f64) -> [f64; 6] {
    [1.0, u, v, u * u, u * v, v * v]
}

/// Least-squares coefficients of [`terms`] through `pts` (`u`, `v`, `z`), by the normal
/// equations and Gaussian elimination with partial pivoting; `None` when they are
/// singular (too few or degenerate points).
fn fit_quadratic(pts: &[(f64, f64, f64)]) -> Option<[f64; 6]> {
    if pts.len() < 6 {
        return None;
    }
    let mut a = [[0.0f64; 7]; 6];
    for &(u, v, z) in pts {
        let t = terms(u, v);
        for (row, ti) in a.iter_mut().zip(t) {
            for (x, tj) in row.iter_mut().zip(t) {
                *x += ti * tj;
            }
            row[6] += ti * z;
        }
    }
    let scale = (0..6).map(|i| a[i][i]).fold(0.0f64, f64::max);
    for col in 0..6 {
        let pivot = (col..6).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[pivot][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, pivot);
        let p = a[col];
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / p[col];
                for (x, y) in row[col..].iter_mut().zip(&p[col..]) {
                    *x -= f * y;
                }
            }
        }
    }
    let mut c = [0.0; 6];
    for (i, (ci, row)) in c.iter_mut().zip(&a).enumerate() {
        *ci = row[6] / row[i];
    }
    Some(c)
}

/// The object in front of the table in a frame (`rgb` and its `depth`, of the same size),
/// or `None` when the sizes differ, or no surface or no component of at least
/// [`MIN_SAMPLES`] grid samples is found.
pub fn find_foreground(rgb: &RgbImage, depth: &DepthImage) -> Option<Foreground> {
    depth.check_shape().ok()?;
    if rgb.dimensions() != (depth.width, depth.height) {
        return None;
    }
    let (w, h) = (depth.width as usize, depth.height as usize);
    let margin = |n: usize| ((n as f64 * (1.0 - WINDOW) / 2.0) as usize) / STEP;
    let (gx0, gy0) = (margin(w), margin(h));
    let (gw, gh) = (w.div_ceil(STEP) - 2 * gx0, h.div_ceil(STEP) - 2 * gy0);
    if gw < 3 || gh < 3 {
        return None;
    }
    // grid sample -> (scaled u, scaled v, depth or NaN)
    let (su, sv) = (2.0 / w as f64, 2.0 / h as f64);
    let sample = |gx: usize, gy: usize| {
        let (x, y) = ((gx0 + gx) * STEP, (gy0 + gy) * STEP);
        (
            x as f64 * su - 1.0,
            y as f64 * sv - 1.0,
            depth.data[y * w + x],
        )
    };
    let mut pts = Vec::with_capacity(gw * gh);
    for gy in 0..gh {
        for gx in 0..gw {
            let (u, v, z) = sample(gx, gy);
            if DepthImage::is_reading(z) {
                pts.push((u, v, z as f64));
            }
        }
    }
    let surface =
        |c: &[f64; 6], u: f64, v: f64| terms(u, v).iter().zip(c).map(|(t, c)| t * c).sum::<f64>();
    let mut fit = fit_quadratic(&pts)?;
    for band in [0.05, 0.02, 0.008] {
        let inliers: Vec<_> = pts
            .iter()
            .copied()
            .filter(|&(u, v, z)| (z - surface(&fit, u, v)).abs() <= band)
            .collect();
        fit = fit_quadratic(&inliers).unwrap_or(fit);
    }
    // The table's colour: the window's per-channel median.
    let colour = |gx: usize, gy: usize| {
        rgb.get_pixel(((gx0 + gx) * STEP) as u32, ((gy0 + gy) * STEP) as u32)
            .0
    };
    let mut table = [0i32; 3];
    for (ch, t) in table.iter_mut().enumerate() {
        let mut v: Vec<u8> = (0..gw * gh).map(|i| colour(i % gw, i / gw)[ch]).collect();
        let mid = v.len() / 2;
        *t = *v.select_nth_unstable(mid).1 as i32;
    }
    // Foreground mask on the grid, then its components.
    let mut mask = vec![false; gw * gh];
    for gy in 0..gh {
        for gx in 0..gw {
            let (u, v, z) = sample(gx, gy);
            let raised =
                DepthImage::is_reading(z) && z as f64 - surface(&fit, u, v) <= -MIN_HEIGHT_M;
            let c = colour(gx, gy);
            let coloured = (0..3).any(|ch| (c[ch] as i32 - table[ch]).abs() > COLOUR_DIFF);
            mask[gy * gw + gx] = raised || coloured;
        }
    }
    let mut seen = vec![false; gw * gh];
    let mut best: Option<(bool, Foreground)> = None;
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut x0, mut y0, mut x1, mut y1, mut count) = (usize::MAX, usize::MAX, 0, 0, 0);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % gw, i / gw);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            count += 1;
            for ny in y.saturating_sub(1)..(y + 2).min(gh) {
                for nx in x.saturating_sub(1)..(x + 2).min(gw) {
                    let j = ny * gw + nx;
                    if mask[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if count < MIN_SAMPLES {
            continue;
        }
        let inside = x0 > 0 && y0 > 0 && x1 + 1 < gw && y1 + 1 < gh;
        let px = |g: usize, g0: usize| ((g + g0) * STEP) as f64;
        let found = Foreground {
            bbox: [
                px(x0, gx0),
                px(y0, gy0),
                px(x1, gx0) + STEP as f64,
                px(y1, gy0) + STEP as f64,
            ],
            samples: count,
        };
        // prefer components inside the window, then the larger
        if best.is_none_or(|(b_inside, b)| (inside, count) > (b_inside, b.samples)) {
            best = Some((inside, found));
        }
    }
    best.map(|(_, f)| f)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tilted table at about 0.7 m with a box 4 cm tall on it, some holes and a far
    /// background strip.
    fn scene(box_at: (usize, usize, usize, usize)) -> DepthImage {
        let (w, h) = (320usize, 240usize);
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let table = 0.7 + 0.0002 * x as f32 - 0.0001 * y as f32;
                let (x0, y0, x1, y1) = box_at;
                let v = if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                    table - 0.04
                } else if y < 12 {
                    1.5 // the floor behind the table
                } else if (x * 7 + y * 13) % 97 == 0 {
                    f32::NAN
                } else {
                    table
                };
                data.push(v);
            }
        }
        DepthImage::from_vec(w as u32, h as u32, data).unwrap()
    }

    /// A uniform light-grey colour image of the depth image's size.
    fn grey(d: &DepthImage) -> RgbImage {
        RgbImage::from_pixel(d.width, d.height, image::Rgb([220, 220, 215]))
    }

    #[test]
    fn finds_the_box_on_a_tilted_table() {
        let d = scene((200, 100, 260, 180));
        let f = find_foreground(&grey(&d), &d).unwrap();
        let (cx, cy) = f.centre();
        assert!((cx - 230.0).abs() <= STEP as f64, "{f:?}");
        assert!((cy - 140.0).abs() <= STEP as f64, "{f:?}");
    }

    #[test]
    fn an_empty_table_or_no_readings_find_nothing() {
        let find = |d: &DepthImage| find_foreground(&grey(d), d);
        assert_eq!(find(&scene((0, 0, 0, 0))), None);
        assert_eq!(find(&DepthImage::filled(64, 48, f32::NAN)), None);
        assert_eq!(find(&DepthImage::filled(64, 48, 0.7)), None);
        let bad = DepthImage {
            width: 10,
            height: 10,
            data: vec![0.7; 3],
        };
        assert_eq!(find_foreground(&RgbImage::new(10, 10), &bad), None);
        // a colour image of another size
        let d = scene((200, 100, 260, 180));
        assert_eq!(find_foreground(&RgbImage::new(32, 24), &d), None);
    }

    #[test]
    fn a_flat_object_is_found_by_its_colour() {
        let d = scene((0, 0, 0, 0));
        let mut rgb = grey(&d);
        for y in 60..90 {
            for x in 100..180 {
                rgb.put_pixel(x, y, image::Rgb([30, 200, 40]));
            }
        }
        let f = find_foreground(&rgb, &d).unwrap();
        let (cx, cy) = f.centre();
        assert!(
            (cx - 140.0).abs() <= STEP as f64 && (cy - 75.0).abs() <= STEP as f64,
            "{f:?}"
        );
    }
}
