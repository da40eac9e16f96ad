//! Tiny synthetic data sets for tests and smoke runs.
//!
//! - [`write_tiny_cornell`] (Cornell layout): each image is a grey table with one coloured
//!   bar lying at a random place and angle; its positive grasps are rectangles across the
//!   bar's short side (the gripper closes on its width).
//! - [`write_tiny_vmrd`] (VMRD layout): each image shows a blue "box" with a red "cup"
//!   lying on it (the cup is the box's child), one grasp per object across its short side.
//!
//! Physically simulated piles are the `mtgrasp-sim` crate's job; these are just enough
//! to exercise training, validation and prediction end to end.

use mtgrasp_data::image_io::{DepthImage, RgbImage};
use mtgrasp_data::vmrd::{ImageSet, write_image_set, write_images, write_sample};
use mtgrasp_data::{DataError, GraspAnn, ObjectAnn, Sample, VMRD_CLASSES, class_index};
use mtgrasp_geometry::BBox;
use mtgrasp_geometry::GraspRect;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// Writes `n` samples `pcd1000`, `pcd1001`, ... of `size x size` pixels into `dir`
/// (`pcdNNNNr.png`, `cpos` / `cneg` files, and with `depth` a `pcdNNNNd.tiff`: a table at
/// 0.70 m with the bar 3 cm closer), plus an `objects.tsv` giving every two images one
/// object id. Deterministic for a seed.
pub fn write_tiny_cornell(
    dir: &Path,
    n: usize,
    size: u32,
    seed: u64,
    depth: bool,
) -> Result<(), DataError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = f64::from(size);
    let mut rows = Vec::new();
    for k in 0..n {
        let id = format!("pcd{:04}", 1000 + k);
        let cx = rng.random_range(0.35 * s..0.65 * s);
        let cy = rng.random_range(0.35 * s..0.65 * s);
        let angle = rng.random_range(-1.5..1.5f64);
        let length = rng.random_range(0.35 * s..0.5 * s);
        let thickness = rng.random_range(0.10 * s..0.16 * s);
        let colour = [
            rng.random_range(150..255u8),
            rng.random_range(20..120u8),
            rng.random_range(20..200u8),
        ];
        let (sin, cos) = angle.sin_cos();
        // Inside the bar: |along| <= length / 2 and |across| <= thickness / 2.
        let inside = |x: f64, y: f64| {
            let (dx, dy) = (x - cx, y - cy);
            let along = dx * cos + dy * sin;
            let across = -dx * sin + dy * cos;
            along.abs() <= length / 2.0 && across.abs() <= thickness / 2.0
        };
        let rgb = RgbImage::from_fn(size, size, |x, y| {
            if inside(f64::from(x), f64::from(y)) {
                image::Rgb(colour)
            } else {
                image::Rgb([110, 110, 105])
            }
        });
        // Grasps close across the bar: opening along the bar's normal, at three places.
        let grasp_angle = angle + std::f64::consts::FRAC_PI_2;
        let grasps = [-0.2, 0.0, 0.2]
            .iter()
            .map(|t| {
                let r = GraspRect::new(
                    cx + t * length * cos,
                    cy + t * length * sin,
                    thickness * 1.8,
                    thickness * 0.8,
                    grasp_angle,
                );
                GraspAnn {
                    corners: r.corners(),
                    object: None,
                    positive: true,
                }
            })
            .chain(std::iter::once(GraspAnn {
                // A negative: along the bar (the gripper cannot close on its length).
                corners: GraspRect::new(cx, cy, length * 1.3, thickness, angle).corners(),
                object: None,
                positive: false,
            }))
            .collect();
        let d = depth.then(|| {
            let data = (0..size * size)
                .map(|i| {
                    let (x, y) = (f64::from(i % size), f64::from(i / size));
                    if inside(x, y) { 0.67 } else { 0.70 }
                })
                .collect();
            DepthImage::from_vec(size, size, data).expect("size matches")
        });
        let sample = Sample {
            id: id.clone(),
            image_path: dir.join(format!("{id}r.png")),
            depth_path: None,
            size: Some((size, size)),
            objects: vec![],
            grasps,
            object_key: None,
        };
        mtgrasp_data::cornell::write_sample(dir, &sample, Some(&rgb), d.as_ref())?;
        rows.push((id, format!("{}", k / 2), format!("bar{}", k / 2)));
    }
    mtgrasp_data::cornell::write_objects_tsv(dir, &rows)
}

/// Writes `n` VMRD-format samples `00001`, `00002`, ... of `size x size` pixels into
/// `dir` (annotations, grasps, JPEG images, and `trainval` / `test` image sets holding the
/// first `n - n / 4` and the last `n / 4` ids). Classes are the 31 VMRD classes; every
/// image has a "box" (index 1) with a "cup" (index 2) on it. Deterministic for a seed.
pub fn write_tiny_vmrd(dir: &Path, n: usize, size: u32, seed: u64) -> Result<(), DataError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = f64::from(size);
    let classes: Vec<String> = VMRD_CLASSES.iter().map(|c| c.to_string()).collect();
    let class = |name: &str| class_index(&classes, name).expect("a VMRD class");
    let mut ids = Vec::with_capacity(n);
    for k in 0..n {
        let id = format!("{:05}", k + 1);
        // The box: a large rectangle; the cup: a smaller one overlapping its upper part.
        let (bw, bh) = (
            rng.random_range(0.40 * s..0.55 * s),
            rng.random_range(0.30 * s..0.40 * s),
        );
        let (bx, by) = (
            rng.random_range(0.05 * s..0.95 * s - bw),
            rng.random_range(0.30 * s..0.95 * s - bh),
        );
        let box_ = BBox::new(bx, by, bx + bw, by + bh);
        let (cw, ch) = (
            rng.random_range(0.15 * s..0.22 * s),
            rng.random_range(0.20 * s..0.28 * s),
        );
        let cx0 = rng.random_range(bx..bx + bw - cw);
        let cy0 = (by - 0.5 * ch).max(0.0);
        let cup = BBox::new(cx0, cy0, cx0 + cw, cy0 + ch);
        let inside =
            |b: &BBox, x: f64, y: f64| x >= b.xmin && x <= b.xmax && y >= b.ymin && y <= b.ymax;
        let rgb = RgbImage::from_fn(size, size, |x, y| {
            let (x, y) = (f64::from(x), f64::from(y));
            if inside(&cup, x, y) {
                image::Rgb([210, 40, 40])
            } else if inside(&box_, x, y) {
                image::Rgb([40, 70, 200])
            } else {
                image::Rgb([120, 120, 115])
            }
        });
        let across = |b: &BBox, object: u32| {
            let (w, h) = (b.xmax - b.xmin, b.ymax - b.ymin);
            // Close across the shorter side.
            let (opening, jaw, angle) = if w < h {
                (w * 1.2, w * 0.5, 0.0)
            } else {
                (h * 1.2, h * 0.5, std::f64::consts::FRAC_PI_2)
            };
            let c = b.centre();
            GraspAnn {
                corners: GraspRect::new(c.x, c.y, opening, jaw, angle).corners(),
                object: Some(object),
                positive: true,
            }
        };
        let objects = vec![
            ObjectAnn {
                index: 1,
                class: class("box"),
                bbox: box_,
                difficult: false,
                parents: vec![],
                children: vec![2],
            },
            ObjectAnn {
                index: 2,
                class: class("cup"),
                bbox: cup,
                difficult: false,
                parents: vec![1],
                children: vec![],
            },
        ];
        let grasps = vec![across(&box_, 1), across(&cup, 2)];
        let (image_path, _) = write_images(dir, &id, &rgb, None)?;
        let sample = Sample {
            id: id.clone(),
            image_path,
            depth_path: None,
            size: Some((size, size)),
            objects,
            grasps,
            object_key: None,
        };
        write_sample(dir, &sample, &classes)?;
        ids.push(id);
    }
    let test = ids.split_off(n - n / 4);
    write_image_set(dir, &ImageSet::new("trainval", ids))?;
    write_image_set(dir, &ImageSet::new("test", test))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_loadable_cornell_folder() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_cornell(dir.path(), 4, 64, 1, true).unwrap();
        let ds = mtgrasp_data::Dataset::load(dir.path()).unwrap();
        assert_eq!(ds.samples.len(), 4);
        assert_eq!(ds.samples[0].positive_grasps().count(), 3);
        assert!(ds.samples[0].depth_path.is_some());
        assert_eq!(ds.samples[2].object_key.as_deref(), Some("1"));
    }

    #[test]
    fn writes_a_loadable_vmrd_folder() {
        let dir = tempfile::tempdir().unwrap();
        write_tiny_vmrd(dir.path(), 4, 64, 1).unwrap();
        let ds = mtgrasp_data::Dataset::load(dir.path()).unwrap();
        assert_eq!(ds.samples.len(), 4);
        let s = &ds.samples[0];
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.objects[0].children, vec![2]);
        assert_eq!(s.grasps.len(), 2);
        let test = mtgrasp_data::vmrd::read_image_set(dir.path(), "test").unwrap();
        assert_eq!(test, vec!["00004".to_string()]);
    }
}
