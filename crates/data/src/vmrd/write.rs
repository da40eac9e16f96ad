//! Writing samples, their images and a whole data set in the VMRD layout.

use super::{
    IMAGES_DIR, ImageSet, annotation_path, annotation_xml, depth_path, grasp_path, grasps_text,
    image_set_path, write_image_set,
};
use crate::atomic::write_atomic_bytes;
use crate::image_io::{DepthImage, RgbImage};
use crate::{DataError, Dataset, Sample};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Writes `Annotations/ID.xml` and `Grasps/ID.txt` of one sample, atomically. Images are
/// written separately ([`write_images`]).
pub fn write_sample(root: &Path, sample: &Sample, classes: &[String]) -> Result<(), DataError> {
    let ann = annotation_path(root, &sample.id);
    let xml = annotation_xml(sample, classes).map_err(|m| DataError::file(&ann, m))?;
    let gp = grasp_path(root, &sample.id);
    let grasps = grasps_text(sample).map_err(|m| DataError::file(&gp, m))?;
    write_atomic_bytes(&ann, xml.as_bytes())?;
    write_atomic_bytes(&gp, grasps.as_bytes())
}

/// Writes the images of sample `id`: `JPEGImages/ID.jpg` (JPEG quality
/// [`crate::image_io::JPEG_QUALITY`]) and, when given, `Depth/ID.png` (16-bit mm).
/// Returns the paths written, for [`Sample::image_path`] / [`Sample::depth_path`].
pub fn write_images(
    root: &Path,
    id: &str,
    rgb: &RgbImage,
    depth: Option<&DepthImage>,
) -> Result<(PathBuf, Option<PathBuf>), DataError> {
    let img = root.join(IMAGES_DIR).join(format!("{id}.jpg"));
    crate::image_io::save_rgb(&img, rgb)?;
    let d = match depth {
        Some(d) => {
            let p = depth_path(root, id);
            crate::image_io::save_depth_png_mm(&p, d)?;
            Some(p)
        }
        None => None,
    };
    Ok((img, d))
}

/// Copies (or converts) a sample's image and depth files into the VMRD layout under
/// `root`: a JPEG is copied byte for byte, any other image is re-encoded as JPEG; a depth
/// PNG is copied, any other depth file converted to 16-bit millimetres. Files already in
/// place are left alone.
fn copy_images(root: &Path, sample: &Sample) -> Result<(), DataError> {
    let src = &sample.image_path;
    let is_jpeg = src
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("jpeg"));
    let dst = root.join(IMAGES_DIR).join(format!("{}.jpg", sample.id));
    if !same_file(src, &dst) {
        if is_jpeg {
            let bytes = std::fs::read(src).map_err(|e| DataError::io(src, e))?;
            write_atomic_bytes(&dst, &bytes)?;
        } else {
            crate::image_io::save_rgb(&dst, &crate::image_io::load_rgb(src)?)?;
        }
    }
    if let Some(src) = &sample.depth_path {
        let dst = depth_path(root, &sample.id);
        if !same_file(src, &dst) {
            if src
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("png"))
            {
                let bytes = std::fs::read(src).map_err(|e| DataError::io(src, e))?;
                write_atomic_bytes(&dst, &bytes)?;
            } else {
                crate::image_io::save_depth_png_mm(&dst, &crate::image_io::load_depth(src)?)?;
            }
        }
    }
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Writes a whole data set in the VMRD layout under `root`: every sample's annotation and
/// grasps, its image (copied from [`Sample::image_path`], converted to JPEG if needed) and
/// depth (from [`Sample::depth_path`], converted to 16-bit mm PNG if needed), and the given
/// image sets. Every file is written atomically; ids in an image set must be samples of
/// the data set. Labels, image sets and the presence of the source images are checked
/// before anything is written.
pub fn write_dataset(
    root: &Path,
    dataset: &Dataset,
    image_sets: &[ImageSet],
) -> Result<(), DataError> {
    let ids: BTreeSet<&str> = dataset.samples.iter().map(|s| s.id.as_str()).collect();
    for set in image_sets {
        if let Some(bad) = set.ids.iter().find(|i| !ids.contains(i.as_str())) {
            return Err(DataError::file(
                image_set_path(root, &set.name),
                format!("image set lists {bad}, which is not a sample of the data set"),
            ));
        }
    }
    // Everything that can be checked is checked before the first file is written.
    let mut texts = Vec::with_capacity(dataset.samples.len());
    for s in &dataset.samples {
        let ann = annotation_path(root, &s.id);
        let xml = annotation_xml(s, &dataset.classes).map_err(|m| DataError::file(&ann, m))?;
        let gp = grasp_path(root, &s.id);
        let grasps = grasps_text(s).map_err(|m| DataError::file(&gp, m))?;
        if !s.image_path.is_file() {
            return Err(DataError::file(&s.image_path, "missing image"));
        }
        if let Some(d) = s.depth_path.as_ref().filter(|d| !d.is_file()) {
            return Err(DataError::file(d, "missing depth image"));
        }
        texts.push((ann, xml, gp, grasps));
    }
    for (s, (ann, xml, gp, grasps)) in dataset.samples.iter().zip(texts) {
        write_atomic_bytes(&ann, xml.as_bytes())?;
        write_atomic_bytes(&gp, grasps.as_bytes())?;
        copy_images(root, s)?;
    }
    for set in image_sets {
        write_image_set(root, set)?;
    }
    Ok(())
}
