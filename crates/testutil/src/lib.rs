//! The shared test harness of the workspace, in the spirit of ripgrep's `tests/util.rs`:
//! the fixture folders, temporary copies of them, the real sample data behind
//! `MTGRASP_DATA`, and builders for [`Sample`]s. Every crate's tests use it (as a
//! dev-dependency) instead of reaching into another crate's folders by relative path.
//!
//! # The real sample data
//! Tests that need the real Cornell sample or the VMRD photos call [`real_data`]: it
//! returns `$MTGRASP_DATA/<name>` when that folder exists. When it does not, the test
//! **fails** if `CI` is set (CI sets it) or `MTGRASP_REQUIRE_DATA=1`, with a message
//! naming the variable, its value and the missing folder; otherwise it is skipped with a
//! line written straight to the terminal's stderr (libtest captures `println!`, so a
//! printed "skipped" would not be seen).

pub mod synthetic;

use image::Rgb;
use mtgrasp_data::image_io::{DepthImage, RgbImage, save_depth_png_mm, save_rgb};
use mtgrasp_data::{GraspAnn, ObjectAnn, Sample};
use mtgrasp_geometry::{BBox, GraspRect};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The variable naming the folder of the real sample data (holding `cornell/` and
/// `vmrd-photos/`).
pub const DATA_VAR: &str = "MTGRASP_DATA";

/// Whether a missing data folder fails the test instead of skipping it.
pub fn data_required() -> bool {
    let set = |k: &str| std::env::var_os(k).is_some_and(|v| !v.is_empty() && v != "0");
    set("CI") || set("MTGRASP_REQUIRE_DATA")
}

/// Why `$MTGRASP_DATA/name` is not usable, or the folder.
fn locate(name: &str) -> Result<PathBuf, String> {
    let Some(root) = std::env::var_os(DATA_VAR) else {
        return Err(format!(
            "{DATA_VAR} is not set (it must name the folder holding {name}/)"
        ));
    };
    let dir = PathBuf::from(&root).join(name);
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(format!(
            "{DATA_VAR}={} has no folder {name}/ ({} is missing)",
            Path::new(&root).display(),
            dir.display()
        ))
    }
}

/// The real data folder `$MTGRASP_DATA/name` (`cornell`, `vmrd-photos`), or `None` when
/// the test should be skipped. Panics, naming what is missing, when the data is required
/// ([`data_required`]).
///
/// ```no_run
/// let Some(cornell) = mtgrasp_testutil::real_data("cornell") else { return };
/// ```
pub fn real_data(name: &str) -> Option<PathBuf> {
    match locate(name) {
        Ok(dir) => Some(dir),
        Err(why) => unavailable(&format!("the real sample data: {why}")),
    }
}

/// What a test does when something it needs (`what`: data, a program, a GPU adapter) is
/// not on this machine: panics naming it when tests are required to run in full
/// ([`data_required`]: `.ci/run` installs everything and sets `CI`), else writes
/// "skipped <test>: ..." straight to stderr (libtest captures the print macros) and
/// returns `None`, for the test to return early.
pub fn unavailable<T>(what: &str) -> Option<T> {
    if data_required() {
        panic!("this test needs {what} (CI or MTGRASP_REQUIRE_DATA is set)");
    }
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("a test");
    let _ = writeln!(std::io::stderr().lock(), "skipped {test}: needs {what}");
    None
}

/// An external program a test drives (headless Chromium, schemathesis): the path in the
/// variable `var` if set, else the first of `names` found on `PATH`. Missing, it is
/// `None` (the test is skipped with a line on stderr), or a panic naming how to install
/// it when tests are required to run in full ([`data_required`]: `.ci/run` installs
/// these tools and sets `CI`).
pub fn external_tool(var: &str, names: &[&str], install: &str) -> Option<PathBuf> {
    let found = match std::env::var_os(var).filter(|v| !v.is_empty()) {
        Some(p) => Some(PathBuf::from(p)).filter(|p| p.is_file()),
        None => std::env::var_os("PATH").and_then(|path| {
            std::env::split_paths(&path)
                .flat_map(|dir| names.iter().map(move |n| dir.join(n)))
                .find(|p| p.is_file())
        }),
    };
    if found.is_some() {
        return found;
    }
    unavailable(&format!(
        "an external program: {} not found (set {var} or put it on PATH; {install})",
        names.join(" / ")
    ))
}

/// The fixture folder (or file) `name` of the workspace: `crates/testutil/fixtures/name`
/// (`cornell`, `vmrd`, `vmrd-broken`; see `fixtures/README.md`).
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// Copies the folder `from` into `to` (created), recursively.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap_or_else(|e| panic!("{}: {e}", to.display()));
    let entries = std::fs::read_dir(from).unwrap_or_else(|e| panic!("{}: {e}", from.display()));
    for e in entries {
        let p = e.unwrap().path();
        let dst = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dst);
        } else {
            std::fs::copy(&p, &dst).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
}

/// A temporary copy of fixture `name`, to change without touching the original.
pub fn fixture_copy(name: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&fixture(name), dir.path());
    dir
}

/// A VMRD fixture (`vmrd`, `vmrd-broken`) copied to a temporary folder with a 64x48 JPEG for every annotation except
/// those in `no_image`, and a depth PNG for 00002.
pub fn vmrd_fixture_copy(name: &str, no_image: &[&str]) -> tempfile::TempDir {
    let dir = fixture_copy(name);
    for e in std::fs::read_dir(dir.path().join("Annotations")).unwrap() {
        let id = e
            .unwrap()
            .path()
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if no_image.contains(&id.as_str()) {
            continue;
        }
        let img = RgbImage::from_fn(64, 48, |x, y| Rgb([(x * 4) as u8, (y * 5) as u8, 80]));
        save_rgb(&dir.path().join(format!("JPEGImages/{id}.jpg")), &img).unwrap();
    }
    if name == "vmrd" {
        let d = DepthImage::from_vec(
            64,
            48,
            (0..64 * 48)
                .map(|i| 0.6 + (i % 64) as f32 * 0.001)
                .collect(),
        )
        .unwrap();
        save_depth_png_mm(&dir.path().join("Depth/00002.png"), &d).unwrap();
    }
    dir
}

/// A [`Sample`] under construction, e.g.
/// `SampleBuilder::new("00001").size(640, 480).object(1, cup, bbox, &[]).grasp(&rect,
/// Some(1), true).build()`.
#[derive(Debug, Clone)]
pub struct SampleBuilder {
    sample: Sample,
}

impl SampleBuilder {
    /// A sample with id `id`, image `id.png`, no depth, no size, no labels.
    pub fn new(id: &str) -> Self {
        Self {
            sample: Sample {
                id: id.to_string(),
                image_path: PathBuf::from(format!("{id}.png")),
                depth_path: None,
                size: None,
                objects: Vec::new(),
                grasps: Vec::new(),
                object_key: None,
            },
        }
    }

    /// The image file.
    pub fn image(mut self, path: impl Into<PathBuf>) -> Self {
        self.sample.image_path = path.into();
        self
    }

    /// The depth file.
    pub fn depth(mut self, path: impl Into<PathBuf>) -> Self {
        self.sample.depth_path = Some(path.into());
        self
    }

    /// The image size in pixels.
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.sample.size = Some((width, height));
        self
    }

    /// The physical object's key (object-wise splits).
    pub fn object_key(mut self, key: &str) -> Self {
        self.sample.object_key = Some(key.to_string());
        self
    }

    /// An object with VMRD id `index`, class index `class` and box `bbox`, lying on the
    /// objects with ids `parents` (their `children` lists are updated when present).
    pub fn object(mut self, index: u32, class: usize, bbox: BBox, parents: &[u32]) -> Self {
        for o in &mut self.sample.objects {
            if parents.contains(&o.index) {
                o.children.push(index);
            }
        }
        let children = self
            .sample
            .objects
            .iter()
            .filter(|o| o.parents.contains(&index))
            .map(|o| o.index)
            .collect();
        self.sample.objects.push(ObjectAnn {
            index,
            class,
            bbox,
            difficult: false,
            parents: parents.to_vec(),
            children,
        });
        self
    }

    /// A grasp rectangle on object `object` (VMRD id), positive or negative.
    pub fn grasp(mut self, rect: &GraspRect, object: Option<u32>, positive: bool) -> Self {
        self.sample.grasps.push(GraspAnn {
            corners: rect.corners(),
            object,
            positive,
        });
        self
    }

    /// The sample.
    pub fn build(self) -> Sample {
        self.sample
    }
}

/// A textured `w x h` JPEG at quality 90, colour or grey: every 8x8 block holds data, so a
/// file cut short misses blocks (what the truncation tests need).
pub fn textured_jpeg(w: u32, h: u32, grey: bool) -> Vec<u8> {
    let px: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let (x, y) = (i % w, i / w);
            [
                (x * 7 % 256) as u8,
                (y * 3 % 256) as u8,
                ((x ^ y) % 256) as u8,
            ]
        })
        .collect();
    let mut out = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90);
    if grey {
        let g: Vec<u8> = px.chunks(3).map(|c| c[0] / 2 + c[1] / 2).collect();
        enc.encode(&g, w, h, image::ExtendedColorType::L8).unwrap();
    } else {
        enc.encode(&px, w, h, image::ExtendedColorType::Rgb8)
            .unwrap();
    }
    out
}

/// `png` with the width and height of its header replaced and the header's CRC computed
/// anew: a well-formed file that claims another size than its data holds (a decompression
/// bomb's header, or rows that are not there).
pub fn png_with_size(png: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut png = png.to_vec();
    png[16..20].copy_from_slice(&w.to_be_bytes());
    png[20..24].copy_from_slice(&h.to_be_bytes());
    // CRC-32 of the IHDR chunk's type and data (bytes 12..29), as the PNG format has it
    let mut c = !0u32;
    for &x in &png[12..29] {
        c ^= u32::from(x);
        for _ in 0..8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    png[29..33].copy_from_slice(&(!c).to_be_bytes());
    png
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_links_relations_both_ways() {
        let s = SampleBuilder::new("00001")
            .size(64, 48)
            .object(1, 0, BBox::new(0.0, 0.0, 30.0, 30.0), &[])
            .object(2, 5, BBox::new(5.0, 5.0, 20.0, 20.0), &[1])
            .grasp(&GraspRect::new(10.0, 10.0, 8.0, 4.0, 0.0), Some(2), true)
            .build();
        assert_eq!(s.object(1).unwrap().children, [2]);
        assert_eq!(s.object(2).unwrap().parents, [1]);
        assert_eq!(s.positive_grasps().count(), 1);
        assert_eq!(s.image_path, PathBuf::from("00001.png"));
    }

    #[test]
    fn fixtures_exist_and_copy() {
        assert!(fixture("vmrd").join("Annotations").is_dir());
        let copy = fixture_copy("cornell");
        assert!(std::fs::read_dir(copy.path()).unwrap().count() > 0);
    }

    #[test]
    fn missing_data_is_named() {
        let e = locate("surely-not-a-folder-here").unwrap_err();
        assert!(e.contains("surely-not-a-folder-here"), "{e}");
    }
}
