//! VMRD v2 (Visual Manipulation Relationship Dataset): reader, checked reader and writer.
//!
//! # Layout
//! ```text
//! ROOT/Annotations/NNNNN.xml      Pascal VOC + <index>, <father>, <children>
//! ROOT/Grasps/NNNNN.txt           x1 y1 x2 y2 x3 y3 x4 y4 OBJ_INDEX [ignored tokens]
//! ROOT/JPEGImages/NNNNN.jpg       the RGB image (NNNNN.png also accepted)
//! ROOT/Depth/NNNNN.png            optional: 16-bit grey depth in millimetres, 0 = none
//! ROOT/ImageSets/Main/{trainval,test}.txt   one id per line
//! ```
//! An annotation:
//! ```xml
//! <annotation>
//!   <filename>00001.jpg</filename>
//!   <size><width>640</width><height>480</height><depth>3</depth></size>
//!   <object>
//!     <name>box</name>              <!-- compared lower-cased and trimmed -->
//!     <difficult>0</difficult>      <!-- optional -->
//!     <bndbox><xmin>11</xmin><ymin>21</ymin><xmax>101</xmax><ymax>81</ymax></bndbox>
//!     <index>1</index>              <!-- object id in the image -->
//!     <father><num>2</num></father> <!-- ids of the objects under this one -->
//!     <children/>                   <!-- ids of the objects on top of this one -->
//!   </object>
//! </annotation>
//! ```
//!
//! # Decisions
//! - Boxes are 1-based on disk and 0-based in memory (minus one on read, plus one on
//!   write), as the reference loader does. Grasp corners are used as written, as the
//!   reference loader does (no shift).
//! - Class names must be one of [`VMRD_CLASSES`](crate::VMRD_CLASSES); an unknown class is
//!   an error at its line.
//! - Missing `<index>` is an error (grasps and relations need it); a duplicated index,
//!   a relation to an id not in the image or to the object itself is an error; a relation
//!   stated on one side only (A lists B as child but B does not list A as father) is a
//!   warning, since the reference evaluation reads each side on its own.
//! - A grasp line needs at least 9 tokens; further tokens (the real files' trailing class
//!   name or extra columns) are ignored. The object index may be written as a float
//!   (`"3.0"`), as the reference reads it through `float`. A grasp with a `NaN` corner is
//!   dropped with a warning, as in Cornell. A missing grasp file is a warning (no grasps).
//! - Every VMRD grasp is positive (`GraspAnn::positive = true`); writing a negative grasp is
//!   an error rather than a silent loss.
//! - `Sample::size` comes from `<size>`, or from the image header when `<size>` is missing
//!   or zero.
//!
//! # Files of this module
//! - `annotation.rs`: the annotation XML, reader and writer;
//! - `grasps.rs`: grasp files, reader and writer;
//! - `image_sets.rs`: image-set files, reader and writer;
//! - `read.rs`: loading a whole folder;
//! - `write.rs`: writing samples, images and a whole data set.

mod annotation;
mod grasps;
mod image_sets;
mod read;
mod write;

pub use annotation::{
    Annotation, MAX_OBJECTS_PER_IMAGE, annotation_xml, parse_annotation, read_annotation,
};
pub use grasps::{GraspFile, MAX_GRASPS_PER_FILE, grasps_text, parse_grasps, read_grasps};
pub use image_sets::{ImageSet, image_set_names, parse_image_set, read_image_set, write_image_set};
pub use read::{load, load_checked};
pub use write::{write_dataset, write_images, write_sample};

use std::path::{Path, PathBuf};

/// The annotation folder.
pub const ANNOTATIONS_DIR: &str = "Annotations";
/// The grasp folder.
pub const GRASPS_DIR: &str = "Grasps";
/// The image folder.
pub const IMAGES_DIR: &str = "JPEGImages";
/// The optional depth folder.
pub const DEPTH_DIR: &str = "Depth";
/// The image-set folder.
pub const IMAGE_SETS_DIR: &str = "ImageSets/Main";

/// The path of an image set file.
pub fn image_set_path(root: &Path, name: &str) -> PathBuf {
    root.join(IMAGE_SETS_DIR).join(format!("{name}.txt"))
}

/// Where the image of sample `id` is: `JPEGImages/ID.jpg`, else `JPEGImages/ID.png` if that
/// exists; the `.jpg` path when neither does.
pub fn image_path(root: &Path, id: &str) -> PathBuf {
    let dir = root.join(IMAGES_DIR);
    let jpg = dir.join(format!("{id}.jpg"));
    if jpg.is_file() {
        return jpg;
    }
    let png = dir.join(format!("{id}.png"));
    if png.is_file() { png } else { jpg }
}

/// `Depth/ID.png`.
pub fn depth_path(root: &Path, id: &str) -> PathBuf {
    root.join(DEPTH_DIR).join(format!("{id}.png"))
}

/// `Annotations/ID.xml`.
pub fn annotation_path(root: &Path, id: &str) -> PathBuf {
    root.join(ANNOTATIONS_DIR).join(format!("{id}.xml"))
}

/// `Grasps/ID.txt`.
pub fn grasp_path(root: &Path, id: &str) -> PathBuf {
    root.join(GRASPS_DIR).join(format!("{id}.txt"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn parsers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let p = Path::new("fuzz");
            let _ = parse_annotation(&text, p);
            let _ = parse_grasps(&text, p, None);
            let _ = parse_image_set(&text, p);
        }
    }
}
