//! Every file format mtgrasp reads or writes, and every split of a data set.
//!
//! This crate turns files into [`Sample`]s (an image, an optional depth image, objects with
//! boxes, classes, ids and parent/child links, grasp rectangles tied to objects) and back.
//! Nothing above it parses a file. It knows:
//! - the Cornell grasping data set (`pcdNNNNr.png`, `pcdNNNNd.tiff`, `pcdNNNN.txt` point
//!   clouds, `cpos` / `cneg` rectangles, `z.txt` or `objects.tsv` object ids): [`cornell`];
//! - VMRD v2 (Pascal-VOC XML with `index` / `father` / `children`, grasp text files, image
//!   sets, optional 16-bit depth): [`vmrd`], reader and writer;
//! - colour and depth images (PNG, JPEG, float TIFF in metres, 16-bit PNG in millimetres)
//!   and depth clean-up (hole inpainting, normalisation): [`image_io`];
//! - image-wise and object-wise k-fold splits, the 90/10 ratio split, and their list
//!   files: [`split`];
//! - label-preserving augmentation (crops, flips, rotations, colour and depth noise):
//!   [`augment`];
//! - validation and summary of a whole folder (what `mtgrasp data check` prints):
//!   [`check`].
//!
//! Every loader has a strict form (`load`: the first error) and a checked form
//! (`load_checked`: everything that loaded plus every [`Problem`], each naming its file
//! and line). Every file is written atomically ([`atomic`]), and no output replaces an
//! input or a file its command did not write ([`outputs`]).
//!
//! Pixel coordinates are 0-based pixel indices everywhere in memory (VOC files are 1-based
//! on disk and converted on read and write). Depth is in metres.
//!
//! Decisions left open by the specification are written in each module's doc (`cornell`,
//! `vmrd`, `split`, `augment`, `check`).

pub mod atomic;
pub mod augment;
pub mod bounded;
pub mod check;
pub mod classes;
pub mod cornell;
mod error;
pub mod image_io;
pub mod outputs;
mod report;
mod sample;
pub mod split;
mod text;
pub mod vmrd;

pub use check::{CheckOptions, CheckReport, DatasetSummary, check};
pub use classes::{VMRD_CLASSES, class_index};
pub use error::DataError;
pub use image_io::{DepthImage, RgbImage};
pub use report::{DroppedRects, LoadReport, Problem, Severity};
pub use sample::{Dataset, DatasetFormat, GraspAnn, ObjectAnn, Sample, detect_format};
pub use split::{Split, SplitError};
