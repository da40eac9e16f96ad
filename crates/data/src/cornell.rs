//! The Cornell grasping data set: reader, checked reader and writer.
//!
//! # Layout
//! A folder holding, per sample `pcdNNNN` (directly, or in sub-folders `01/` ... `10/` as
//! the original archive unpacks):
//! - `pcdNNNNr.png`: the RGB image, 640x480 (required);
//! - `pcdNNNNcpos.txt` / `pcdNNNNcneg.txt`: positive / negative grasp rectangles, 4 lines
//!   `x y` per rectangle (x = column, y = row; `p0 -> p1` is the gripper opening). Real
//!   files have CRLF endings, trailing spaces and `NaN NaN` lines: a rectangle with any NaN
//!   corner is dropped, as every reference loader does, and counted
//!   ([`LoadReport::dropped`], with a warning naming the line);
//! - `pcdNNNNd.tiff`: float32 480x640 depth in metres, as written by the GG-CNN
//!   preprocessing (optional);
//! - `pcdNNNN.txt`: the point cloud, PCD v0.7 ASCII (optional). When there is no
//!   `d.tiff`, [`crate::Sample::depth_path`] points at the point cloud and
//!   [`crate::image_io::load_depth`] turns it into depth with [`read_pcd_depth`];
//! - object identity for object-wise splits, from the first of `objects.tsv`, `z.txt`,
//!   `processedData/z.txt` found in the folder ([`parse_objects_tsv`], [`parse_z_txt`]).
//!
//! # Decisions
//! - Sample ids are the file stems as the data set names them (`pcd0100`); samples are
//!   sorted by id. The same id in two sub-folders is an error.
//! - Rectangle corners are kept exactly as in the files (the reference evaluation and
//!   GG-CNN use them as 0-based pixel coordinates).
//! - Blank lines in rectangle files are ignored; the remaining line count must be a
//!   multiple of 4, else the file is truncated (an error at its last line).
//! - `Sample::size` is read from the PNG header, so a missing or unreadable image is an
//!   error at load time; pixels are decoded only on demand (or by `data check`).
//! - `Sample::object_key` is the object id as written in the ids file (`"12"`); the
//!   object's name is in [`LoadReport::object_names`].

use crate::image_io::{DepthImage, RgbImage};
use crate::report::LoadReport;
use crate::text::{content_lines, fields, fmt_num, parse_f64, read_text};
use crate::{DataError, Dataset, DatasetFormat, GraspAnn, Sample};
use mtgrasp_geometry::Point;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Width of every Cornell image, pixels.
pub const IMAGE_WIDTH: u32 = 640;
/// Height of every Cornell image, pixels.
pub const IMAGE_HEIGHT: u32 = 480;

/// The rectangles of one `cpos` / `cneg` file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RectFile {
    /// Rectangles whose four corners are all numbers, in file order.
    pub rects: Vec<[Point; 4]>,
    /// First line (1-based) of every rectangle dropped because a corner was `NaN`.
    pub dropped_nan_lines: Vec<usize>,
}

/// Parses a rectangle file (`cpos` / `cneg`): 4 lines `x y` per rectangle. `path` names the
/// file in errors. A line that is not two numbers, an infinite value, or a line count that
/// is not a multiple of 4 is an error with the line; `NaN` corners drop their rectangle.
pub fn parse_rects(text: &str, path: &Path) -> Result<RectFile, DataError> {
    let mut out = RectFile::default();
    let mut corners: Vec<(usize, Point)> = Vec::with_capacity(4);
    let mut last_line = 0;
    for (line, content) in content_lines(text) {
        last_line = line;
        let tokens = fields(content, 2..=2, path, line, |n| {
            format!("expected two numbers `x y`, found {n} fields")
        })?;
        let x = parse_f64(tokens[0], path, line, "x")?;
        let y = parse_f64(tokens[1], path, line, "y")?;
        if x.is_infinite() || y.is_infinite() {
            return Err(DataError::at_line(
                path,
                line,
                "corner coordinate is infinite",
            ));
        }
        corners.push((line, Point::new(x, y)));
        if corners.len() == 4 {
            let first = corners[0].0;
            if corners.iter().all(|(_, p)| p.is_finite()) {
                out.rects
                    .push([corners[0].1, corners[1].1, corners[2].1, corners[3].1]);
            } else {
                out.dropped_nan_lines.push(first);
            }
            corners.clear();
        }
    }
    if !corners.is_empty() {
        return Err(DataError::at_line(
            path,
            last_line,
            format!(
                "truncated file: the last rectangle has {} of its 4 corner lines",
                corners.len()
            ),
        ));
    }
    Ok(out)
}

/// Reads and parses a rectangle file ([`parse_rects`]).
pub fn read_rects(path: &Path) -> Result<RectFile, DataError> {
    parse_rects(&read_text(path)?, path)
}

/// Builds a `width x height` depth image (metres) from a Cornell point cloud, exactly as
/// the GG-CNN preprocessing does.
///
/// Reference: `dougsm/ggcnn`, `utils/dataset_processing/image.py`,
/// `DepthImage.from_pcd(pcd_filename, shape)` (used by
/// `utils/dataset_processing/generate_cornell_depth.py`): for each point line
/// `x y z rgb index`, pixel row `index // width`, column `index % width` gets the point's
/// Euclidean norm `sqrt(x² + y² + z²)`; pixels without a point stay 0; the image is divided
/// by 1000 (the cloud is in millimetres). GG-CNN then inpaints the zeros before writing
/// `pcdNNNNd.tiff`; here that is a separate step ([`DepthImage::inpainted`]).
///
/// Unlike GG-CNN, which skips any line that is not five numbers, this reader checks the
/// header (`FIELDS` must have 5 fields ending in `index`, `DATA` must be `ascii`) and
/// reports a malformed point line, a bad number or an index outside the image as an error
/// with the line number. A later point for the same pixel overwrites an earlier one, as in
/// GG-CNN.
pub fn parse_pcd_depth(
    text: &str,
    path: &Path,
    width: u32,
    height: u32,
) -> Result<DepthImage, DataError> {
    let mut data = vec![0f32; width as usize * height as usize];
    let mut in_data = false;
    let mut fields_ok = false;
    let pixels = u64::from(width) * u64::from(height);
    for (line, content) in content_lines(text) {
        if !in_data {
            if content.starts_with('#') {
                continue;
            }
            let mut it = content.split_whitespace();
            let key = it.next().unwrap_or_default().to_ascii_uppercase();
            let rest: Vec<&str> = it.collect();
            match key.as_str() {
                "FIELDS" => {
                    if rest.len() != 5 || !rest[4].eq_ignore_ascii_case("index") {
                        return Err(DataError::at_line(
                            path,
                            line,
                            format!(
                                "expected 5 point fields `x y z rgb index`, found `{}`",
                                rest.join(" ")
                            ),
                        ));
                    }
                    fields_ok = true;
                }
                "DATA" => {
                    if !rest
                        .first()
                        .is_some_and(|d| d.eq_ignore_ascii_case("ascii"))
                    {
                        return Err(DataError::at_line(
                            path,
                            line,
                            format!(
                                "only ASCII point clouds are supported, found DATA `{}`",
                                rest.join(" ")
                            ),
                        ));
                    }
                    if !fields_ok {
                        return Err(DataError::at_line(path, line, "DATA before a FIELDS line"));
                    }
                    in_data = true;
                }
                "VERSION" | "SIZE" | "TYPE" | "COUNT" | "WIDTH" | "HEIGHT" | "VIEWPOINT"
                | "POINTS" => {}
                _ => {
                    return Err(DataError::at_line(
                        path,
                        line,
                        format!("not a PCD header line: `{content}`"),
                    ));
                }
            }
            continue;
        }
        let tokens = fields(content, 5..=5, path, line, |n| {
            format!("expected 5 values `x y z rgb index`, found {n}")
        })?;
        let x = parse_f64(tokens[0], path, line, "x")?;
        let y = parse_f64(tokens[1], path, line, "y")?;
        let z = parse_f64(tokens[2], path, line, "z")?;
        parse_f64(tokens[3], path, line, "rgb")?;
        let index = tokens[4].parse::<u64>().map_err(|_| {
            DataError::at_line(path, line, format!("bad pixel index {:?}", tokens[4]))
        })?;
        if index >= pixels {
            return Err(DataError::at_line(
                path,
                line,
                format!("pixel index {index} outside the {width}x{height} image"),
            ));
        }
        let norm_mm = (x * x + y * y + z * z).sqrt();
        data[index as usize] = (norm_mm / 1000.0) as f32;
    }
    if !in_data {
        return Err(DataError::file(
            path,
            "no `DATA ascii` line: not a PCD point cloud",
        ));
    }
    Ok(DepthImage {
        width,
        height,
        data,
    })
}

/// Reads a Cornell point cloud file as depth ([`parse_pcd_depth`]).
pub fn read_pcd_depth(path: &Path, width: u32, height: u32) -> Result<DepthImage, DataError> {
    parse_pcd_depth(&read_text(path)?, path, width, height)
}

/// The physical object of each image, for object-wise splits.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObjectIds {
    /// Sample id (`pcdNNNN`) -> (object id, object name).
    pub by_sample: BTreeMap<String, (String, String)>,
}

/// `"pcd0100"`, `"0100"` or `"100"` -> `"pcd0100"`; `None` if not such an id.
fn normalise_sample_id(token: &str) -> Option<String> {
    let digits = token.strip_prefix("pcd").unwrap_or(token);
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u64 = digits.parse().ok()?;
    Some(format!("pcd{n:04}"))
}

fn insert_object(
    ids: &mut ObjectIds,
    path: &Path,
    line: usize,
    sample: String,
    object: &str,
    name: &str,
) -> Result<(), DataError> {
    match ids.by_sample.get(&sample) {
        Some((o, _)) if o != object => Err(DataError::at_line(
            path,
            line,
            format!("{sample} is given object {object} here but object {o} earlier"),
        )),
        Some(_) => Ok(()),
        None => {
            ids.by_sample
                .insert(sample, (object.to_string(), name.to_string()));
            Ok(())
        }
    }
}

/// Parses an `objects.tsv`: a header line `image<TAB>object<TAB>name`, then one line per
/// image (`pcd0100<TAB>0<TAB>stapler`; the name column may be missing). Repeated lines must
/// agree.
pub fn parse_objects_tsv(text: &str, path: &Path) -> Result<ObjectIds, DataError> {
    let mut ids = ObjectIds::default();
    let mut lines = content_lines(text);
    match lines.next() {
        Some((_, header)) if header.split('\t').next().map(str::trim) == Some("image") => {}
        Some((line, _)) => {
            return Err(DataError::at_line(
                path,
                line,
                "expected the header `image<TAB>object<TAB>name`",
            ));
        }
        None => return Ok(ids),
    }
    for (line, content) in lines {
        let cols: Vec<&str> = content.split('\t').map(str::trim).collect();
        if cols.len() < 2 || cols[1].is_empty() {
            return Err(DataError::at_line(
                path,
                line,
                "expected `image<TAB>object<TAB>name`",
            ));
        }
        let sample = normalise_sample_id(cols[0])
            .ok_or_else(|| DataError::at_line(path, line, format!("bad image id {:?}", cols[0])))?;
        let name = cols.get(2).copied().unwrap_or("");
        insert_object(&mut ids, path, line, sample, cols[1], name)?;
    }
    Ok(ids)
}

/// Parses the Cornell data set's own `z.txt` (in `processedData/`): whitespace-separated
/// lines `image_number object_id name ...` (further columns ignored; an image appears on
/// several lines, which must agree), as read by e.g. the `processedData/z.txt` readers
/// that take `line.split()[:3]`.
pub fn parse_z_txt(text: &str, path: &Path) -> Result<ObjectIds, DataError> {
    let mut ids = ObjectIds::default();
    for (line, content) in content_lines(text) {
        let cols = fields(content, 3.., path, line, |n| {
            format!("expected `image_number object_id name ...`, found {n} columns")
        })?;
        let sample = normalise_sample_id(cols[0]).ok_or_else(|| {
            DataError::at_line(path, line, format!("bad image number {:?}", cols[0]))
        })?;
        if cols[1].parse::<u64>().is_err() {
            return Err(DataError::at_line(
                path,
                line,
                format!("bad object id {:?}: expected an integer", cols[1]),
            ));
        }
        insert_object(&mut ids, path, line, sample, cols[1], cols[2])?;
    }
    Ok(ids)
}

/// The object-id file of a Cornell folder: the first of `objects.tsv`, `z.txt`,
/// `processedData/z.txt` that exists.
pub fn find_object_file(root: &Path) -> Option<PathBuf> {
    ["objects.tsv", "z.txt", "processedData/z.txt"]
        .iter()
        .map(|n| root.join(n))
        .find(|p| p.is_file())
}

/// Reads an object-id file, choosing the parser by name (`*.tsv` or `z.txt`).
pub fn read_object_ids(path: &Path) -> Result<ObjectIds, DataError> {
    let text = read_text(path)?;
    if path.extension().is_some_and(|e| e == "tsv") {
        parse_objects_tsv(&text, path)
    } else {
        parse_z_txt(&text, path)
    }
}

/// Sample ids and the folder holding each, found in `root` and its direct sub-folders.
fn find_samples(
    root: &Path,
    report: &mut LoadReport,
) -> Result<BTreeMap<String, PathBuf>, DataError> {
    let mut found: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut dirs = vec![root.to_path_buf()];
    let entries = std::fs::read_dir(root).map_err(|e| DataError::io(root, e))?;
    let mut subdirs: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    dirs.extend(subdirs);
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            report.warn(DataError::file(&dir, "cannot list folder"));
            continue;
        };
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        for name in names {
            let Some(digits) = name
                .strip_prefix("pcd")
                .and_then(|s| s.strip_suffix("cpos.txt"))
            else {
                continue;
            };
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                continue;
            }
            let id = format!("pcd{digits}");
            if let Some(first) = found.get(&id) {
                report.error(DataError::file(
                    dir.join(&name),
                    format!("sample {id} also exists in {}", first.display()),
                ));
                continue;
            }
            found.insert(id, dir.clone());
        }
    }
    Ok(found)
}

/// Loads one sample; `Err` is an error that leaves the sample out.
fn load_sample(
    id: &str,
    dir: &Path,
    object_key: Option<String>,
    report: &mut LoadReport,
) -> Result<Sample, DataError> {
    let image_path = dir.join(format!("{id}r.png"));
    if !image_path.is_file() {
        return Err(DataError::file(&image_path, "missing image"));
    }
    let (w, h) = crate::image_io::image_dimensions(&image_path)?;
    let cpos = dir.join(format!("{id}cpos.txt"));
    let cneg = dir.join(format!("{id}cneg.txt"));
    let pos = read_rects(&cpos)?;
    let neg = if cneg.is_file() {
        read_rects(&cneg)?
    } else {
        report.warn(DataError::file(
            &cneg,
            "missing: the sample has no negative rectangles",
        ));
        RectFile::default()
    };
    for (file, rf, positive) in [(&cpos, &pos, true), (&cneg, &neg, false)] {
        for &line in &rf.dropped_nan_lines {
            report.warn(DataError::at_line(
                file,
                line,
                "rectangle with NaN corners dropped",
            ));
        }
        if positive {
            report.dropped.positive += rf.dropped_nan_lines.len();
        } else {
            report.dropped.negative += rf.dropped_nan_lines.len();
        }
    }
    if pos.rects.is_empty() {
        report.warn(DataError::file(
            &cpos,
            "no positive rectangle: the sample cannot be scored",
        ));
    }
    let tiff = dir.join(format!("{id}d.tiff"));
    let pcd = dir.join(format!("{id}.txt"));
    let depth_path = if tiff.is_file() {
        Some(tiff)
    } else if pcd.is_file() {
        Some(pcd)
    } else {
        None
    };
    let grasps = pos
        .rects
        .iter()
        .map(|c| (c, true))
        .chain(neg.rects.iter().map(|c| (c, false)))
        .map(|(c, positive)| GraspAnn {
            corners: *c,
            object: None,
            positive,
        })
        .collect();
    Ok(Sample {
        id: id.to_string(),
        image_path,
        depth_path,
        size: Some((w, h)),
        objects: Vec::new(),
        grasps,
        object_key,
    })
}

/// Loads a Cornell folder, collecting every problem instead of stopping at the first
/// (see the module doc for the layout). `Err` only when `root` cannot be listed.
pub fn load_checked(root: &Path) -> Result<LoadReport, DataError> {
    let mut report = LoadReport::new(Dataset {
        format: DatasetFormat::Cornell,
        root: root.to_path_buf(),
        classes: Vec::new(),
        samples: Vec::new(),
    });
    let found = find_samples(root, &mut report)?;
    if found.is_empty() {
        report.error(DataError::file(
            root,
            "no Cornell sample (pcdNNNNcpos.txt) found",
        ));
    }
    let ids_file = find_object_file(root);
    let ids = match &ids_file {
        Some(p) => match read_object_ids(p) {
            Ok(ids) => Some(ids),
            Err(e) => {
                report.error(e);
                None
            }
        },
        None => {
            report.warn(DataError::file(
                root,
                "no objects.tsv or z.txt: object ids unknown, object-wise splits unavailable",
            ));
            None
        }
    };
    for (id, dir) in &found {
        let key = ids
            .as_ref()
            .and_then(|o| o.by_sample.get(id))
            .map(|(k, _)| k.clone());
        if key.is_none()
            && let (Some(_), Some(p)) = (&ids, &ids_file)
        {
            report.warn(DataError::file(p, format!("no object id for {id}")));
        }
        match load_sample(id, dir, key, &mut report) {
            Ok(s) => report.dataset.samples.push(s),
            Err(e) => {
                report.error(e);
                report.samples_skipped += 1;
            }
        }
    }
    if let (Some(ids), Some(p)) = (ids, &ids_file) {
        for (sample, (key, name)) in ids.by_sample {
            if !found.contains_key(&sample) {
                report.warn(DataError::file(
                    p,
                    format!("{sample} listed but not in the folder"),
                ));
            }
            report.object_names.entry(key).or_insert(name);
        }
    }
    Ok(report)
}

/// Loads a Cornell folder; the first error found is returned (NaN rectangles are dropped
/// silently, see [`load_checked`] for the count).
pub fn load(root: &Path) -> Result<Dataset, DataError> {
    load_checked(root)?.into_result()
}

/// The text of a rectangle file: 4 lines `x y` per rectangle (LF endings, numbers written
/// so that they read back exactly).
pub fn rects_text<'a>(rects: impl IntoIterator<Item = &'a [Point; 4]>) -> String {
    let mut s = String::new();
    for r in rects {
        for p in r {
            let _ = writeln!(s, "{} {}", fmt_num(p.x), fmt_num(p.y));
        }
    }
    s
}

/// Writes one sample in the Cornell layout into `root`: `IDcpos.txt` and `IDcneg.txt`
/// (always, possibly empty), and, when given, `IDr.png` and `IDd.tiff` (float32 metres).
/// Every file is written atomically. Object ids go in [`write_objects_tsv`].
pub fn write_sample(
    root: &Path,
    sample: &Sample,
    rgb: Option<&RgbImage>,
    depth: Option<&DepthImage>,
) -> Result<(), DataError> {
    let id = &sample.id;
    if normalise_sample_id(id).is_none() {
        return Err(DataError::file(
            root,
            format!("Cornell sample id must look like pcdNNNN, got {id:?}"),
        ));
    }
    for g in &sample.grasps {
        if !g.corners.iter().all(Point::is_finite) {
            return Err(DataError::file(
                root.join(format!("{id}cpos.txt")),
                "a grasp has non-finite corners",
            ));
        }
    }
    let pos = rects_text(
        sample
            .grasps
            .iter()
            .filter(|g| g.positive)
            .map(|g| &g.corners),
    );
    let neg = rects_text(
        sample
            .grasps
            .iter()
            .filter(|g| !g.positive)
            .map(|g| &g.corners),
    );
    crate::atomic::write_atomic_bytes(&root.join(format!("{id}cpos.txt")), pos.as_bytes())?;
    crate::atomic::write_atomic_bytes(&root.join(format!("{id}cneg.txt")), neg.as_bytes())?;
    if let Some(img) = rgb {
        crate::image_io::save_rgb(&root.join(format!("{id}r.png")), img)?;
    }
    if let Some(d) = depth {
        crate::image_io::save_depth_tiff(&root.join(format!("{id}d.tiff")), d)?;
    }
    Ok(())
}

/// Writes `root/objects.tsv` (atomically) from `(sample id, object id, object name)`
/// rows. Tabs or newlines inside a field are an error.
pub fn write_objects_tsv(root: &Path, rows: &[(String, String, String)]) -> Result<(), DataError> {
    let path = root.join("objects.tsv");
    let mut s = String::from("image\tobject\tname\n");
    for (image, object, name) in rows {
        if [image, object, name]
            .iter()
            .any(|f| f.contains(['\t', '\n', '\r']))
        {
            return Err(DataError::file(
                &path,
                format!("field with a tab or newline in row for {image:?}"),
            ));
        }
        let _ = writeln!(s, "{image}\t{object}\t{name}");
    }
    crate::atomic::write_atomic_bytes(&path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn rects_with_crlf_trailing_spaces_and_nan() {
        let text = "1 2 \r\n3 4\r\n5 6 \r\n7 8\r\nNaN NaN \r\n1 1\r\n2 2\r\nNaN NaN\r\n";
        let r = parse_rects(text, Path::new("x")).unwrap();
        assert_eq!(r.rects.len(), 1);
        assert_eq!(r.rects[0][3], Point::new(7.0, 8.0));
        assert_eq!(r.dropped_nan_lines, vec![5]);
    }

    #[test]
    fn rect_errors_name_the_line() {
        let p = Path::new("pcd0001cpos.txt");
        let e = parse_rects("1 2\n3 4\n5 6\n", p).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.message.contains("truncated"));
        let e = parse_rects("1 2\n3 x\n", p).unwrap_err();
        assert_eq!(e.line, Some(2));
        let e = parse_rects("1 2 3\n", p).unwrap_err();
        assert_eq!(e.line, Some(1));
        let e = parse_rects("1 inf\n", p).unwrap_err();
        assert!(e.message.contains("infinite"));
        assert_eq!(parse_rects("", p).unwrap(), RectFile::default());
    }

    #[test]
    fn pcd_depth_is_the_euclidean_norm_in_metres() {
        let text = "# .PCD v.7 - Point Cloud Data file format\n\
            FIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n\
            WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n\
            300 400 0 4.2108e+06 0\r\n0 0 1000 0 5\n1000 2000 2000 0 11\n";
        let d = parse_pcd_depth(text, Path::new("p.txt"), 4, 3).unwrap();
        assert_eq!(d.get(0, 0), Some(0.5));
        assert_eq!(d.get(1, 1), Some(1.0)); // index 5 = row 1, col 1
        assert_eq!(d.get(3, 2), Some(3.0)); // index 11 = row 2, col 3
        assert_eq!(d.hole_count(), 9);
    }

    #[test]
    fn pcd_errors() {
        let head = "FIELDS x y z rgb index\nDATA ascii\n";
        let p = Path::new("p.txt");
        let e = parse_pcd_depth(&format!("{head}1 2 3 0\n"), p, 4, 3).unwrap_err();
        assert_eq!(e.line, Some(3));
        let e = parse_pcd_depth(&format!("{head}1 2 3 0 12\n"), p, 4, 3).unwrap_err();
        assert!(e.message.contains("outside"));
        let e = parse_pcd_depth(&format!("{head}1 a 3 0 1\n"), p, 4, 3).unwrap_err();
        assert!(e.message.contains("bad number"));
        let e = parse_pcd_depth("FIELDS x y z\nDATA ascii\n", p, 4, 3).unwrap_err();
        assert_eq!(e.line, Some(1));
        let e = parse_pcd_depth("FIELDS x y z rgb index\nDATA binary\n", p, 4, 3).unwrap_err();
        assert!(e.message.contains("ASCII"));
        assert!(parse_pcd_depth("FIELDS x y z rgb index\n", p, 4, 3).is_err());
    }

    #[test]
    fn object_id_files() {
        let p = Path::new("objects.tsv");
        let ids = parse_objects_tsv(
            "image\tobject\tname\npcd0100\t0\tstapler\n101\t1\tshoe\n",
            p,
        )
        .unwrap();
        assert_eq!(ids.by_sample["pcd0100"], ("0".into(), "stapler".into()));
        assert_eq!(ids.by_sample["pcd0101"].0, "1");
        assert!(parse_objects_tsv("pcd0100\t0\n", p).is_err());
        let e = parse_objects_tsv("image\tobject\nfoo\t1\n", p).unwrap_err();
        assert_eq!(e.line, Some(2));
        let e = parse_objects_tsv("image\tobject\npcd1\t1\npcd0001\t2\n", p).unwrap_err();
        assert_eq!(e.line, Some(3));

        let z = Path::new("z.txt");
        let ids = parse_z_txt("100 0 stapler 1 2\n100 0 stapler 3 4\n0101 7 shoe\n", z).unwrap();
        assert_eq!(ids.by_sample.len(), 2);
        assert_eq!(ids.by_sample["pcd0101"], ("7".into(), "shoe".into()));
        assert_eq!(parse_z_txt("100 0\n", z).unwrap_err().line, Some(1));
        assert_eq!(parse_z_txt("100 x shoe\n", z).unwrap_err().line, Some(1));
        assert_eq!(
            parse_z_txt("100 0 a\n100 1 a\n", z).unwrap_err().line,
            Some(2)
        );
    }

    /// Feeds `text` to every parser of this module (the fuzz tests: none may panic).
    fn run_every_parser(text: &str) {
        let p = Path::new("fuzz");
        let _ = parse_rects(text, p);
        let _ = parse_pcd_depth(text, p, 8, 4);
        let _ = parse_objects_tsv(text, p);
        let _ = parse_z_txt(text, p);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn parsers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            run_every_parser(&String::from_utf8_lossy(&bytes));
        }

        #[test]
        fn parsers_never_panic_on_near_valid_text(
            lines in proptest::collection::vec(
                prop_oneof![
                    Just("1 2".to_string()), Just("NaN NaN".to_string()), Just("".to_string()),
                    Just("FIELDS x y z rgb index".to_string()), Just("DATA ascii".to_string()),
                    Just("1 2 3 0 5".to_string()), Just("1e999 2 3 0 99999999999".to_string()),
                    Just("image\tobject\tname".to_string()), Just("pcd0100\t3\tx".to_string()),
                    "[ -~]{0,12}",
                ],
                0..20)
        ) {
            run_every_parser(&lines.join("\r\n"));
        }

        #[test]
        fn rect_text_round_trips(pts in proptest::collection::vec((-1e4f64..1e4, -1e4f64..1e4), 0..12)) {
            let rects: Vec<[Point; 4]> = pts.chunks_exact(4)
                .map(|c| [0, 1, 2, 3].map(|i| Point::new(c[i].0, c[i].1)))
                .collect();
            let back = parse_rects(&rects_text(&rects), Path::new("x")).unwrap();
            prop_assert_eq!(back.rects, rects);
        }
    }
}
