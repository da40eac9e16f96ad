//! Validating a data set and summarising it: what `mtgrasp data check` prints.
//!
//! [`check`] loads a folder with the format's checked loader (collecting problems instead
//! of stopping), then, per sample, decodes the image and the depth (unless
//! [`CheckOptions::decode_images`] is off, when only the image header is read) and checks
//! that they agree with the labels. The result is a [`CheckReport`]: a
//! [`DatasetSummary`] and every [`Problem`]. The set is **broken** when any problem is an
//! error (see [`Severity`]); warnings are listed but not fatal.
//!
//! Checks after loading (besides those of [`crate::cornell`] and [`crate::vmrd`]):
//! - errors: an image or depth file that does not decode; a JPEG without its end-of-image
//!   marker (a truncated file that decoders fill in silently); an empty depth file; a
//!   depth image of another size than its image; coordinates absurdly far outside the
//!   image (more than [`ABSURD_FACTOR`] image sizes away); a cycle in an annotation's
//!   "lies on" relations; an id in both the `trainval` and `test` image sets;
//! - warnings: an image whose size differs from the annotation's `<size>`; a box or a
//!   grasp centre outside the image; a zero-size grasp rectangle; a depth image without a
//!   single valid pixel; a VMRD object without any grasp is only counted.
//!
//! Every check is linear in the objects and grasps of a sample (whose numbers the loaders
//! bound: [`crate::vmrd::MAX_OBJECTS_PER_IMAGE`], [`crate::vmrd::MAX_GRASPS_PER_FILE`]).

use crate::report::{DroppedRects, LoadReport, Problem, Severity};
use crate::{DataError, Dataset, DatasetFormat, Sample};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::{self, Write as _};
use std::path::Path;

/// What [`check`] does beyond loading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckOptions {
    /// Decode every image and depth file (slower, catches truncated files). When off, only
    /// image headers are read.
    pub decode_images: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            decode_images: true,
        }
    }
}

/// Minimum, mean and maximum of a count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CountStats {
    /// Smallest.
    pub min: usize,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: usize,
}

impl CountStats {
    /// Statistics of `counts`; `None` when empty.
    pub fn of(counts: impl IntoIterator<Item = usize>) -> Option<Self> {
        let mut it = counts.into_iter();
        let first = it.next()?;
        let (mut min, mut max, mut sum, mut n) = (first, first, first, 1usize);
        for c in it {
            min = min.min(c);
            max = max.max(c);
            sum += c;
            n += 1;
        }
        Some(Self {
            min,
            mean: sum as f64 / n as f64,
            max,
        })
    }
}

impl fmt::Display for CountStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} / {:.1} / {}", self.min, self.mean, self.max)
    }
}

/// The numbers that describe a data set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetSummary {
    /// Layout.
    pub format: DatasetFormat,
    /// Samples loaded.
    pub samples: usize,
    /// Samples found on disk but left out because of an error.
    pub samples_skipped: usize,
    /// Positive grasp rectangles kept.
    pub positives: usize,
    /// Negative grasp rectangles kept (Cornell `cneg`).
    pub negatives: usize,
    /// Rectangles dropped because of `NaN` corners.
    pub dropped: DroppedRects,
    /// Positive grasps per image (min / mean / max).
    pub grasps_per_image: Option<CountStats>,
    /// Objects (VMRD boxes).
    pub objects: usize,
    /// Objects per class, in class order, classes with no object left out.
    pub classes: Vec<(String, usize)>,
    /// Grasps per object (min / mean / max), VMRD.
    pub grasps_per_object: Option<CountStats>,
    /// Objects with no grasp, VMRD.
    pub objects_without_grasps: usize,
    /// Parent links: `(object, object under it)` pairs from `<father>`.
    pub parent_links: usize,
    /// Child links: `(object, object on top of it)` pairs from `<children>`.
    pub child_links: usize,
    /// Distinct related object pairs (from either side).
    pub related_pairs: usize,
    /// Images with at least one relation.
    pub images_with_relations: usize,
    /// Objects per image (min / mean / max), VMRD.
    pub objects_per_image: Option<CountStats>,
    /// Images with a depth file.
    pub images_with_depth: usize,
    /// Cornell: physical objects (distinct object ids) with their name and image count.
    pub physical_objects: Vec<(String, String, usize)>,
    /// Cornell: images without an object id.
    pub images_without_object_id: usize,
    /// VMRD: image sets and their sizes.
    pub image_sets: Vec<(String, usize)>,
}

impl DatasetSummary {
    /// The summary of a loaded data set; `report` adds what loading counted (dropped
    /// rectangles, skipped samples, object names, image sets).
    pub fn new(dataset: &Dataset, report: Option<&LoadReport>) -> Self {
        let samples = &dataset.samples;
        let positives = samples.iter().map(|s| s.positive_grasps().count()).sum();
        let negatives = samples
            .iter()
            .map(|s| s.grasps.iter().filter(|g| !g.positive).count())
            .sum();
        let mut class_counts = vec![0usize; dataset.classes.len()];
        let mut per_object = Vec::new();
        let (mut parent_links, mut child_links, mut related_pairs, mut with_rel) = (0, 0, 0, 0);
        for s in samples {
            let mut pairs = BTreeSet::new();
            for o in &s.objects {
                if let Some(c) = class_counts.get_mut(o.class) {
                    *c += 1;
                }
                per_object.push(
                    s.grasps
                        .iter()
                        .filter(|g| g.object == Some(o.index))
                        .count(),
                );
                parent_links += o.parents.len();
                child_links += o.children.len();
                for &p in o.parents.iter().chain(&o.children) {
                    pairs.insert((o.index.min(p), o.index.max(p)));
                }
            }
            related_pairs += pairs.len();
            with_rel += usize::from(!pairs.is_empty());
        }
        let mut physical: BTreeMap<&str, usize> = BTreeMap::new();
        for s in samples {
            if let Some(k) = &s.object_key {
                *physical.entry(k).or_default() += 1;
            }
        }
        let names = report.map(|r| &r.object_names);
        let mut physical_objects: Vec<(String, String, usize)> = physical
            .into_iter()
            .map(|(k, n)| {
                let name = names.and_then(|m| m.get(k)).cloned().unwrap_or_default();
                (k.to_string(), name, n)
            })
            .collect();
        // numeric ids in numeric order
        physical_objects.sort_by(|a, b| match (a.0.parse::<u64>(), b.0.parse::<u64>()) {
            (Ok(x), Ok(y)) => x.cmp(&y),
            _ => a.0.cmp(&b.0),
        });
        Self {
            format: dataset.format,
            samples: samples.len(),
            samples_skipped: report.map_or(0, |r| r.samples_skipped),
            positives,
            negatives,
            dropped: report.map_or_else(DroppedRects::default, |r| r.dropped),
            grasps_per_image: CountStats::of(samples.iter().map(|s| s.positive_grasps().count())),
            objects: per_object.len(),
            classes: dataset
                .classes
                .iter()
                .zip(class_counts)
                .filter(|(_, n)| *n > 0)
                .map(|(c, n)| (c.clone(), n))
                .collect(),
            objects_without_grasps: per_object.iter().filter(|n| **n == 0).count(),
            grasps_per_object: CountStats::of(per_object.iter().copied()),
            parent_links,
            child_links,
            related_pairs,
            images_with_relations: with_rel,
            objects_per_image: if dataset.format == DatasetFormat::Vmrd {
                CountStats::of(samples.iter().map(|s| s.objects.len()))
            } else {
                None
            },
            images_with_depth: samples.iter().filter(|s| s.depth_path.is_some()).count(),
            images_without_object_id: samples.iter().filter(|s| s.object_key.is_none()).count(),
            physical_objects,
            image_sets: report
                .map(|r| {
                    r.image_sets
                        .iter()
                        .map(|(k, v)| (k.clone(), v.len()))
                        .collect()
                })
                .unwrap_or_default(),
        }
    }

    /// The summary as an aligned two-column table (what `mtgrasp data check` prints).
    pub fn table(&self) -> String {
        let mut rows: Vec<(String, String)> = Vec::new();
        let mut row = |k: &str, v: String| rows.push((k.to_string(), v));
        let format = match self.format {
            DatasetFormat::Cornell => "cornell",
            DatasetFormat::Vmrd => "vmrd",
        };
        row("format", format.into());
        row("samples", self.samples.to_string());
        if self.samples_skipped > 0 {
            row("samples skipped (errors)", self.samples_skipped.to_string());
        }
        let kept = self.positives + self.negatives;
        row(
            "rectangles kept / dropped (NaN)",
            format!("{kept} / {}", self.dropped.total()),
        );
        row(
            "positives / negatives",
            format!("{} / {}", self.positives, self.negatives),
        );
        if self.dropped.total() > 0 {
            row(
                "dropped positives / negatives",
                format!("{} / {}", self.dropped.positive, self.dropped.negative),
            );
        }
        if let Some(s) = self.grasps_per_image {
            row("positive grasps per image (min/mean/max)", s.to_string());
        }
        if self.format == DatasetFormat::Vmrd {
            row("objects", self.objects.to_string());
            if let Some(s) = self.objects_per_image {
                row("objects per image (min/mean/max)", s.to_string());
            }
            if let Some(s) = self.grasps_per_object {
                row("grasps per object (min/mean/max)", s.to_string());
            }
            row(
                "objects without grasps",
                self.objects_without_grasps.to_string(),
            );
            row(
                "relations: parent / child links",
                format!("{} / {}", self.parent_links, self.child_links),
            );
            row("related object pairs", self.related_pairs.to_string());
            row(
                "images with relations",
                self.images_with_relations.to_string(),
            );
            for (name, n) in &self.image_sets {
                row(&format!("image set {name}"), n.to_string());
            }
        }
        row("images with depth", self.images_with_depth.to_string());
        if self.format == DatasetFormat::Cornell {
            row(
                "physical objects (ids)",
                self.physical_objects.len().to_string(),
            );
            if self.images_without_object_id > 0 {
                row(
                    "images without object id",
                    self.images_without_object_id.to_string(),
                );
            }
        }
        let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        let mut s = String::new();
        for (k, v) in &rows {
            let _ = writeln!(s, "{k:<width$}  {v}");
        }
        if !self.classes.is_empty() {
            s.push_str("\nobjects per class:\n");
            let w = self.classes.iter().map(|(c, _)| c.len()).max().unwrap_or(0);
            for (c, n) in &self.classes {
                let _ = writeln!(s, "  {c:<w$}  {n}");
            }
        }
        if !self.physical_objects.is_empty() {
            s.push_str("\nimages per physical object:\n");
            let w = self
                .physical_objects
                .iter()
                .map(|(k, n, _)| k.len() + n.len() + 1)
                .max()
                .unwrap_or(0);
            for (k, name, n) in &self.physical_objects {
                let label = if name.is_empty() {
                    k.clone()
                } else {
                    format!("{k} {name}")
                };
                let _ = writeln!(s, "  {label:<w$}  {n}");
            }
        }
        s
    }
}

/// What [`check`] found.
#[derive(Debug)]
pub struct CheckReport {
    /// The numbers.
    pub summary: DatasetSummary,
    /// Every problem, errors and warnings, in the order found.
    pub problems: Vec<Problem>,
    /// The samples that loaded.
    pub dataset: Dataset,
}

impl CheckReport {
    /// Whether the set is broken (any error).
    pub fn is_broken(&self) -> bool {
        self.problems.iter().any(Problem::is_error)
    }

    /// The errors.
    pub fn errors(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Error)
    }

    /// The warnings.
    pub fn warnings(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Warning)
    }
}

/// Coordinates more than this many image sizes outside the image are errors, not warnings:
/// no labelling tool writes them, and they make area-based metrics meaningless.
pub const ABSURD_FACTOR: f64 = 10.0;

/// A JPEG file must end with the end-of-image marker `FF D9` (a few padding bytes after it
/// are tolerated); `None` when it does, else the problem.
fn truncated_jpeg(path: &Path) -> Option<DataError> {
    let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
    if ext != "jpg" && ext != "jpeg" {
        return None;
    }
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    let tail = len.min(64);
    f.seek(SeekFrom::Start(len - tail)).ok()?;
    let mut buf = Vec::with_capacity(tail as usize);
    f.take(tail).read_to_end(&mut buf).ok()?;
    let ends = buf.windows(2).any(|w| w == [0xFF, 0xD9]);
    (!ends).then(|| {
        DataError::file(
            path,
            "truncated JPEG: no end-of-image marker (FF D9) at the end of the file",
        )
    })
}

/// The ids of the objects that take part in a cycle of "lies on" links (parents), if any.
fn relation_cycle(s: &Sample) -> Option<Vec<u32>> {
    let index: BTreeMap<u32, usize> = s
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| (o.index, i))
        .collect();
    // Iterative depth-first search over parent links: 0 = new, 1 = on the path, 2 = done.
    let mut state = vec![0u8; s.objects.len()];
    for start in 0..s.objects.len() {
        if state[start] != 0 {
            continue;
        }
        let mut stack: Vec<(usize, usize)> = vec![(start, 0)];
        state[start] = 1;
        while let Some(&mut (node, ref mut next)) = stack.last_mut() {
            let parents = &s.objects[node].parents;
            if *next < parents.len() {
                let p = parents[*next];
                *next += 1;
                let Some(&j) = index.get(&p) else { continue };
                match state[j] {
                    0 => {
                        state[j] = 1;
                        stack.push((j, 0));
                    }
                    1 => {
                        let from = stack.iter().position(|&(n, _)| n == j).unwrap_or(0);
                        return Some(
                            stack[from..]
                                .iter()
                                .map(|&(n, _)| s.objects[n].index)
                                .collect(),
                        );
                    }
                    _ => {}
                }
            } else {
                state[node] = 2;
                stack.pop();
            }
        }
    }
    None
}

fn check_sample(root: &Path, s: &Sample, opts: &CheckOptions, problems: &mut Vec<Problem>) {
    if let Some(cycle) = relation_cycle(s) {
        let text: Vec<String> = cycle.iter().map(u32::to_string).collect();
        problems.push(Problem::error(DataError::file(
            crate::vmrd::annotation_path(root, &s.id),
            format!(
                "the relations form a cycle: object {} lies (through its fathers) on itself",
                text.join(" on ")
            ),
        )));
    }
    if opts.decode_images
        && let Some(e) = truncated_jpeg(&s.image_path)
    {
        problems.push(Problem::error(e));
    }
    let size = if opts.decode_images {
        // The network's policy: a grey image is refused by training and predict alike.
        match crate::image_io::load_network_rgb(&s.image_path) {
            Ok(img) => Some(img.dimensions()),
            Err(e) => {
                problems.push(Problem::error(e));
                None
            }
        }
    } else {
        match crate::image_io::image_dimensions(&s.image_path) {
            Ok(d) => Some(d),
            Err(e) => {
                problems.push(Problem::error(e));
                None
            }
        }
    };
    if let (Some(actual), Some(stated)) = (size, s.size)
        && actual != stated
    {
        problems.push(Problem::warning(DataError::file(
            &s.image_path,
            format!(
                "image is {}x{} but the annotation says {}x{}",
                actual.0, actual.1, stated.0, stated.1
            ),
        )));
    }
    if opts.decode_images
        && let Some(dp) = &s.depth_path
    {
        let empty = std::fs::metadata(dp).is_ok_and(|m| m.len() == 0);
        match crate::image_io::load_depth(dp) {
            _ if empty => problems.push(Problem::error(DataError::file(dp, "empty depth file"))),
            Ok(d) => {
                if !d.data.iter().any(|v| v.is_finite() && *v > 0.0) {
                    problems.push(Problem::warning(DataError::file(
                        dp,
                        "the depth image has no valid pixel (all zero or NaN)",
                    )));
                }
                if let Some((w, h)) = size
                    && (d.width, d.height) != (w, h)
                {
                    problems.push(Problem::error(DataError::file(
                        dp,
                        format!("depth is {}x{} but the image is {w}x{h}", d.width, d.height),
                    )));
                }
            }
            Err(e) => problems.push(Problem::error(e)),
        }
    }
    let Some((w, h)) = size.or(s.size) else {
        return;
    };
    let (xmax, ymax) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    let (fw, fh) = (f64::from(w), f64::from(h));
    let absurd = |x: f64, y: f64| {
        x < -ABSURD_FACTOR * fw
            || x > (1.0 + ABSURD_FACTOR) * fw
            || y < -ABSURD_FACTOR * fh
            || y > (1.0 + ABSURD_FACTOR) * fh
    };
    let absurd_objects = s
        .objects
        .iter()
        .filter(|o| absurd(o.bbox.xmin, o.bbox.ymin) || absurd(o.bbox.xmax, o.bbox.ymax))
        .count();
    let absurd_grasps = s
        .grasps
        .iter()
        .filter(|g| g.corners.iter().any(|p| absurd(p.x, p.y)))
        .count();
    if absurd_objects + absurd_grasps > 0 {
        problems.push(Problem::error(DataError::file(
            &s.image_path,
            format!(
                "{absurd_objects} box(es) and {absurd_grasps} grasp(s) of {} have coordinates more than {ABSURD_FACTOR} image sizes outside the {w}x{h} image",
                s.id
            ),
        )));
    }
    for o in &s.objects {
        let b = &o.bbox;
        if b.xmin < 0.0 || b.ymin < 0.0 || b.xmax > xmax || b.ymax > ymax {
            problems.push(Problem::warning(DataError::file(
                crate::vmrd::annotation_path(root, &s.id),
                format!(
                    "box of object {} ({}, {}, {}, {}) leaves the {w}x{h} image",
                    o.index, b.xmin, b.ymin, b.xmax, b.ymax
                ),
            )));
        }
    }
    let mut outside = 0;
    let mut degenerate = 0;
    for g in &s.grasps {
        let Ok(r) = g.rect() else { continue };
        if !(0.0..=xmax).contains(&r.cx) || !(0.0..=ymax).contains(&r.cy) {
            outside += 1;
        }
        if r.width <= 0.0 || r.height <= 0.0 {
            degenerate += 1;
        }
    }
    for (count, what) in [
        (outside, "centred outside the image"),
        (degenerate, "with zero width or height"),
    ] {
        if count > 0 {
            problems.push(Problem::warning(DataError::file(
                &s.image_path,
                format!("{count} grasp rectangle(s) of {} {what}", s.id),
            )));
        }
    }
}

/// An id listed in both `trainval` and `test` would be trained on and scored: an error.
fn check_image_sets(root: &Path, problems: &mut Vec<Problem>) {
    let (Ok(trainval), Ok(test)) = (
        crate::vmrd::read_image_set(root, "trainval"),
        crate::vmrd::read_image_set(root, "test"),
    ) else {
        return; // a missing or broken set is reported by the loader
    };
    let trainval: BTreeSet<&String> = trainval.iter().collect();
    let both: Vec<&str> = test
        .iter()
        .filter(|id| trainval.contains(id))
        .map(String::as_str)
        .collect();
    if !both.is_empty() {
        let shown: Vec<&str> = both.iter().take(5).copied().collect();
        problems.push(Problem::error(DataError::file(
            crate::vmrd::image_set_path(root, "test"),
            format!(
                "{} id(s) are in both trainval and test (e.g. {})",
                both.len(),
                shown.join(", ")
            ),
        )));
    }
}

/// Validates a data set folder (format detected when `format` is `None`) and summarises
/// it. `Err` only when the folder cannot be read or its format not recognised; every
/// problem inside is in the report.
pub fn check(
    root: &Path,
    format: Option<DatasetFormat>,
    opts: &CheckOptions,
) -> Result<CheckReport, DataError> {
    let format = match format {
        Some(f) => f,
        None => crate::detect_format(root)?,
    };
    let report = match format {
        DatasetFormat::Cornell => crate::cornell::load_checked(root)?,
        DatasetFormat::Vmrd => crate::vmrd::load_checked(root)?,
    };
    let mut problems = Vec::new();
    for s in &report.dataset.samples {
        check_sample(root, s, opts, &mut problems);
    }
    if format == DatasetFormat::Vmrd {
        check_image_sets(root, &mut problems);
    }
    let summary = DatasetSummary::new(&report.dataset, Some(&report));
    let mut all = report.problems;
    all.extend(problems);
    Ok(CheckReport {
        summary,
        problems: all,
        dataset: report.dataset,
    })
}
