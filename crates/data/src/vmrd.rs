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
//! - Class names must be one of [`VMRD_CLASSES`]; an unknown class is an error at its line.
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

use crate::atomic::write_atomic_bytes;
use crate::image_io::{DepthImage, RgbImage};
use crate::report::LoadReport;
use crate::text::{content_lines, fields, fmt_num, parse_f64, parse_index, read_text};
use crate::{
    DataError, Dataset, DatasetFormat, GraspAnn, ObjectAnn, Sample, VMRD_CLASSES, class_index,
};
use mtgrasp_geometry::{BBox, Point};
use quick_xml::Writer;
use quick_xml::events::BytesText;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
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

/// A named list of sample ids (`ImageSets/Main/NAME.txt`), e.g. `trainval` or `test`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageSet {
    /// Set name, the file stem (`trainval`).
    pub name: String,
    /// Sample ids in file order.
    pub ids: Vec<String>,
}

impl ImageSet {
    /// An image set from a name and ids.
    pub fn new(name: impl Into<String>, ids: impl IntoIterator<Item = impl Into<String>>) -> Self {
        Self {
            name: name.into(),
            ids: ids.into_iter().map(Into::into).collect(),
        }
    }
}

/// The contents of one annotation file.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// `<size>` as `(width, height)`, when present and non-zero.
    pub size: Option<(u32, u32)>,
    /// Objects in file order, boxes 0-based, classes indexing [`VMRD_CLASSES`].
    pub objects: Vec<ObjectAnn>,
    /// Non-fatal findings (one-sided relations, degenerate boxes, zero size).
    pub warnings: Vec<DataError>,
}

/// An object id and the line it is written on.
type IdAtLine = (u32, usize);

fn line_of(doc: &roxmltree::Document, node: roxmltree::Node) -> usize {
    doc.text_pos_at(node.range().start).row as usize
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn text_of<'a>(node: roxmltree::Node<'a, '_>) -> &'a str {
    node.text().unwrap_or("").trim()
}

/// Parses the text of an annotation file (see the module doc). `path` names the file in
/// errors, which carry the line; the message gives the column where useful.
pub fn parse_annotation(text: &str, path: &Path) -> Result<Annotation, DataError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        DataError::at_line(path, e.pos().row as usize, format!("malformed XML: {e}"))
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "annotation" {
        return Err(DataError::at_line(
            path,
            line_of(&doc, root),
            format!(
                "root element is <{}>, expected <annotation>",
                root.tag_name().name()
            ),
        ));
    }
    let mut warnings = Vec::new();
    let number = |node: roxmltree::Node, what: &str| -> Result<f64, DataError> {
        let v = parse_f64(text_of(node), path, line_of(&doc, node), what)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DataError::at_line(
                path,
                line_of(&doc, node),
                format!("{what} is not finite"),
            ))
        }
    };
    let required = |parent: roxmltree::Node, name: &str| -> Result<f64, DataError> {
        let node = child(parent, name).ok_or_else(|| {
            DataError::at_line(
                path,
                line_of(&doc, parent),
                format!("<{}> without <{name}>", parent.tag_name().name()),
            )
        })?;
        number(node, name)
    };

    let mut size = None;
    if let Some(s) = child(root, "size") {
        let (w, h) = (required(s, "width")?, required(s, "height")?);
        if w < 0.0 || h < 0.0 || w.fract() != 0.0 || h.fract() != 0.0 || w > 1e9 || h > 1e9 {
            return Err(DataError::at_line(
                path,
                line_of(&doc, s),
                format!("bad image size {w} x {h}"),
            ));
        }
        if w == 0.0 || h == 0.0 {
            warnings.push(DataError::at_line(
                path,
                line_of(&doc, s),
                "image size is zero; ignored",
            ));
        } else {
            size = Some((w as u32, h as u32));
        }
    }

    let mut objects: Vec<ObjectAnn> = Vec::new();
    let mut lines: Vec<usize> = Vec::new();
    // the line of every relation id, per object, for the checks after the loop
    let mut relation_lines: Vec<(Vec<IdAtLine>, Vec<IdAtLine>)> = Vec::new();
    for obj in root
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "object")
    {
        let obj_line = line_of(&doc, obj);
        let name_node = child(obj, "name")
            .ok_or_else(|| DataError::at_line(path, obj_line, "<object> without <name>"))?;
        let name = text_of(name_node);
        let class = class_index(&VMRD_CLASSES, name).ok_or_else(|| {
            let pos = doc.text_pos_at(name_node.range().start);
            DataError::at_line(
                path,
                pos.row as usize,
                format!(
                    "unknown class {name:?} (column {}): not one of the {} VMRD classes",
                    pos.col,
                    VMRD_CLASSES.len()
                ),
            )
        })?;
        let bb = child(obj, "bndbox")
            .ok_or_else(|| DataError::at_line(path, obj_line, "<object> without <bndbox>"))?;
        let bbox = BBox::new(
            required(bb, "xmin")? - 1.0,
            required(bb, "ymin")? - 1.0,
            required(bb, "xmax")? - 1.0,
            required(bb, "ymax")? - 1.0,
        );
        if bbox.xmax < bbox.xmin || bbox.ymax < bbox.ymin {
            return Err(DataError::at_line(
                path,
                line_of(&doc, bb),
                "box with xmax < xmin or ymax < ymin",
            ));
        }
        if bbox.xmax == bbox.xmin || bbox.ymax == bbox.ymin {
            warnings.push(DataError::at_line(
                path,
                line_of(&doc, bb),
                "box with zero width or height",
            ));
        }
        let difficult = match child(obj, "difficult") {
            None => false,
            Some(d) => {
                let t = text_of(d);
                match t.parse::<i64>() {
                    Ok(v) => v != 0,
                    Err(_) => {
                        return Err(DataError::at_line(
                            path,
                            line_of(&doc, d),
                            format!("bad <difficult> {t:?}: expected 0 or 1"),
                        ));
                    }
                }
            }
        };
        let index_node = child(obj, "index")
            .ok_or_else(|| DataError::at_line(path, obj_line, "<object> without <index>"))?;
        let index = parse_index(
            text_of(index_node),
            path,
            line_of(&doc, index_node),
            "<index>",
        )?;
        let ids = |tag: &str| -> Result<Vec<IdAtLine>, DataError> {
            let Some(list) = child(obj, tag) else {
                return Ok(Vec::new());
            };
            list.children()
                .filter(|c| c.is_element() && c.tag_name().name() == "num")
                .map(|n| {
                    let l = line_of(&doc, n);
                    parse_index(text_of(n), path, l, &format!("<{tag}> <num>")).map(|v| (v, l))
                })
                .collect()
        };
        let parents = ids("father")?;
        let children = ids("children")?;
        if let Some(i) = objects.iter().position(|o| o.index == index) {
            return Err(DataError::at_line(
                path,
                line_of(&doc, index_node),
                format!(
                    "object index {index} already used by the object at line {}",
                    lines[i]
                ),
            ));
        }
        for &(id, l) in parents.iter().chain(&children) {
            if id == index {
                return Err(DataError::at_line(
                    path,
                    l,
                    format!("object {index} is related to itself"),
                ));
            }
        }
        lines.push(obj_line);
        objects.push(ObjectAnn {
            index,
            class,
            bbox,
            difficult,
            parents: parents.iter().map(|p| p.0).collect(),
            children: children.iter().map(|c| c.0).collect(),
        });
        relation_lines.push((parents, children));
    }
    let known: BTreeSet<u32> = objects.iter().map(|o| o.index).collect();
    for (o, (parents, children)) in objects.iter().zip(&relation_lines) {
        for (list, tag) in [(parents, "father"), (children, "children")] {
            for &(id, l) in list {
                if !known.contains(&id) {
                    return Err(DataError::at_line(
                        path,
                        l,
                        format!(
                            "object {} lists {id} in <{tag}>, but no object has index {id}",
                            o.index
                        ),
                    ));
                }
            }
        }
    }
    // a link should be listed at both ends: in the child's <father>, the father's <children>
    type Links = fn(&ObjectAnn) -> &Vec<u32>;
    for (o, (parents, children)) in objects.iter().zip(&relation_lines) {
        for (list, role, other_role, back) in [
            (parents, "father", "child", (|q| &q.children) as Links),
            (children, "child", "father", |q| &q.parents),
        ] {
            for &(id, l) in list {
                if objects
                    .iter()
                    .any(|q| q.index == id && !back(q).contains(&o.index))
                {
                    warnings.push(DataError::at_line(
                        path,
                        l,
                        format!(
                            "object {} lists {id} as {role}, but {id} does not list {} as \
                             {other_role}",
                            o.index, o.index
                        ),
                    ));
                }
            }
        }
    }
    Ok(Annotation {
        size,
        objects,
        warnings,
    })
}

/// Reads and parses an annotation file ([`parse_annotation`]).
pub fn read_annotation(path: &Path) -> Result<Annotation, DataError> {
    parse_annotation(&read_text(path)?, path)
}

/// The grasps of one grasp file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraspFile {
    /// Grasps in file order, all positive, each tied to its object index.
    pub grasps: Vec<GraspAnn>,
    /// Lines (1-based) of grasps dropped because a corner was `NaN`.
    pub dropped_nan_lines: Vec<usize>,
}

/// Parses a grasp file: one grasp per line, `x1 y1 ... x4 y4 OBJ_INDEX`, extra tokens
/// ignored. When `objects` is given, OBJ_INDEX must be one of them (an error at the line
/// otherwise). `path` names the file in errors.
pub fn parse_grasps(
    text: &str,
    path: &Path,
    objects: Option<&[ObjectAnn]>,
) -> Result<GraspFile, DataError> {
    let mut out = GraspFile::default();
    for (line, content) in content_lines(text) {
        let tokens = fields(content, 9.., path, line, |n| {
            format!(
                "truncated grasp line: expected 8 coordinates and an object index, found {n} fields"
            )
        })?;
        let mut v = [0f64; 8];
        for (i, t) in tokens[..8].iter().enumerate() {
            let what = if i % 2 == 0 { "x" } else { "y" };
            v[i] = parse_f64(t, path, line, what)?;
            if v[i].is_infinite() {
                return Err(DataError::at_line(
                    path,
                    line,
                    "corner coordinate is infinite",
                ));
            }
        }
        let object = parse_index(tokens[8], path, line, "object index")?;
        if let Some(objs) = objects
            && !objs.iter().any(|o| o.index == object)
        {
            return Err(DataError::at_line(
                path,
                line,
                format!("grasp for object index {object}, but the annotation has no such object"),
            ));
        }
        if v.iter().any(|x| x.is_nan()) {
            out.dropped_nan_lines.push(line);
            continue;
        }
        out.grasps.push(GraspAnn {
            corners: [0, 1, 2, 3].map(|i| Point::new(v[2 * i], v[2 * i + 1])),
            object: Some(object),
            positive: true,
        });
    }
    Ok(out)
}

/// Reads and parses a grasp file ([`parse_grasps`]).
pub fn read_grasps(path: &Path, objects: Option<&[ObjectAnn]>) -> Result<GraspFile, DataError> {
    parse_grasps(&read_text(path)?, path, objects)
}

/// The path of an image set file.
pub fn image_set_path(root: &Path, name: &str) -> PathBuf {
    root.join(IMAGE_SETS_DIR).join(format!("{name}.txt"))
}

/// Parses an image set: one id per line (trimmed; blank lines skipped). An id with
/// whitespace inside or listed twice is an error at its line.
pub fn parse_image_set(text: &str, path: &Path) -> Result<Vec<String>, DataError> {
    let mut seen = BTreeMap::new();
    let mut ids = Vec::new();
    for (line, content) in content_lines(text) {
        if content.split_whitespace().count() != 1 {
            return Err(DataError::at_line(
                path,
                line,
                format!("expected one id, found {content:?}"),
            ));
        }
        if let Some(first) = seen.insert(content.to_string(), line) {
            return Err(DataError::at_line(
                path,
                line,
                format!("id {content} already listed at line {first}"),
            ));
        }
        ids.push(content.to_string());
    }
    Ok(ids)
}

/// Reads `ROOT/ImageSets/Main/NAME.txt` (e.g. `read_image_set(root, "trainval")`).
pub fn read_image_set(root: &Path, name: &str) -> Result<Vec<String>, DataError> {
    let path = image_set_path(root, name);
    parse_image_set(&read_text(&path)?, &path)
}

/// Names of the image sets in `ROOT/ImageSets/Main/` (file stems of `*.txt`, sorted);
/// empty when the folder does not exist.
pub fn image_set_names(root: &Path) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(root.join(IMAGE_SETS_DIR)) else {
        return Vec::new();
    };
    let mut names: Vec<String> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == "txt"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    names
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

fn load_sample(root: &Path, id: &str, report: &mut LoadReport) -> Result<Sample, DataError> {
    let ann_path = annotation_path(root, id);
    let ann = read_annotation(&ann_path)?;
    for w in ann.warnings {
        report.warn(w);
    }
    let gpath = grasp_path(root, id);
    let grasps = if gpath.is_file() {
        let g = read_grasps(&gpath, Some(&ann.objects))?;
        for &l in &g.dropped_nan_lines {
            report.warn(DataError::at_line(
                &gpath,
                l,
                "grasp with NaN corners dropped",
            ));
        }
        report.dropped.positive += g.dropped_nan_lines.len();
        g.grasps
    } else {
        report.warn(DataError::file(&gpath, "missing: the sample has no grasps"));
        Vec::new()
    };
    let image_path = image_path(root, id);
    if !image_path.is_file() {
        return Err(DataError::file(&image_path, "missing image"));
    }
    let size = match ann.size {
        Some(s) => Some(s),
        None => Some(crate::image_io::image_dimensions(&image_path)?),
    };
    let d = depth_path(root, id);
    Ok(Sample {
        id: id.to_string(),
        image_path,
        depth_path: d.is_file().then_some(d),
        size,
        objects: ann.objects,
        grasps,
        object_key: None,
    })
}

/// Loads a VMRD folder, collecting every problem instead of stopping at the first (one
/// error at most per file). `Err` only when `ROOT/Annotations` cannot be listed.
pub fn load_checked(root: &Path) -> Result<LoadReport, DataError> {
    let mut report = LoadReport::new(Dataset {
        format: DatasetFormat::Vmrd,
        root: root.to_path_buf(),
        classes: VMRD_CLASSES.iter().map(|c| c.to_string()).collect(),
        samples: Vec::new(),
    });
    let ann_dir = root.join(ANNOTATIONS_DIR);
    let rd = std::fs::read_dir(&ann_dir).map_err(|e| DataError::io(&ann_dir, e))?;
    let mut ids: Vec<String> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml")))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    ids.sort();
    if ids.is_empty() {
        report.error(DataError::file(&ann_dir, "no annotation (*.xml) found"));
    }
    for id in &ids {
        match load_sample(root, id, &mut report) {
            Ok(s) => report.dataset.samples.push(s),
            Err(e) => {
                report.error(e);
                report.samples_skipped += 1;
            }
        }
    }
    let names = image_set_names(root);
    if names.is_empty() {
        report.warn(DataError::file(
            root.join(IMAGE_SETS_DIR),
            "no image sets (trainval.txt / test.txt): no train/test split",
        ));
    }
    let annotated: BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    let mut in_some_set: BTreeSet<String> = BTreeSet::new();
    for name in names {
        let path = image_set_path(root, &name);
        match read_text(&path).and_then(|t| Ok((parse_image_set(&t, &path)?, t))) {
            Ok((set, text)) => {
                for (line, content) in content_lines(&text) {
                    if !annotated.contains(content) {
                        report.error(DataError::at_line(
                            &path,
                            line,
                            format!("id {content} has no annotation file"),
                        ));
                    }
                }
                in_some_set.extend(set.iter().cloned());
                report.image_sets.insert(name, set);
            }
            Err(e) => report.error(e),
        }
    }
    if !report.image_sets.is_empty() {
        let orphans: Vec<&String> = ids.iter().filter(|i| !in_some_set.contains(*i)).collect();
        if !orphans.is_empty() {
            let shown: Vec<&str> = orphans.iter().take(5).map(|s| s.as_str()).collect();
            report.warn(DataError::file(
                root.join(IMAGE_SETS_DIR),
                format!(
                    "{} annotated images are in no image set (first: {})",
                    orphans.len(),
                    shown.join(", ")
                ),
            ));
        }
    }
    Ok(report)
}

/// Loads a VMRD folder (all annotations found, sorted by id); the first error found is
/// returned. Which ids are in which image set: [`read_image_set`].
pub fn load(root: &Path) -> Result<Dataset, DataError> {
    load_checked(root)?.into_result()
}

type XmlResult = std::io::Result<()>;

fn text_el(w: &mut Writer<Vec<u8>>, name: &str, value: &str) -> XmlResult {
    w.create_element(name)
        .write_text_content(BytesText::new(value))?;
    Ok(())
}

/// The annotation XML of a sample (see the module doc): boxes written 1-based, class names
/// from `classes` (which must be VMRD class names).
pub fn annotation_xml(sample: &Sample, classes: &[String]) -> Result<String, String> {
    let mut names = Vec::with_capacity(sample.objects.len());
    let mut seen = BTreeSet::new();
    for o in &sample.objects {
        let name = classes.get(o.class).ok_or_else(|| {
            format!(
                "object {} has class {} outside the class list",
                o.index, o.class
            )
        })?;
        if class_index(&VMRD_CLASSES, name).is_none() {
            return Err(format!("class {name:?} is not a VMRD class"));
        }
        if !o.bbox.is_finite() {
            return Err(format!("object {} has a non-finite box", o.index));
        }
        if !seen.insert(o.index) {
            return Err(format!("object index {} used twice", o.index));
        }
        names.push(name.trim().to_lowercase());
    }
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let io = |e: std::io::Error| e.to_string();
    w.create_element("annotation")
        .write_inner_content(|w| {
            text_el(w, "folder", "VMRD")?;
            text_el(w, "filename", &format!("{}.jpg", sample.id))?;
            if let Some((width, height)) = sample.size {
                w.create_element("size").write_inner_content(|w| {
                    text_el(w, "width", &width.to_string())?;
                    text_el(w, "height", &height.to_string())?;
                    text_el(w, "depth", "3")
                })?;
            }
            for (o, name) in sample.objects.iter().zip(&names) {
                w.create_element("object").write_inner_content(|w| {
                    text_el(w, "name", name)?;
                    text_el(w, "pose", "Unspecified")?;
                    text_el(w, "truncated", "0")?;
                    text_el(w, "difficult", if o.difficult { "1" } else { "0" })?;
                    w.create_element("bndbox").write_inner_content(|w| {
                        text_el(w, "xmin", &fmt_num(o.bbox.xmin + 1.0))?;
                        text_el(w, "ymin", &fmt_num(o.bbox.ymin + 1.0))?;
                        text_el(w, "xmax", &fmt_num(o.bbox.xmax + 1.0))?;
                        text_el(w, "ymax", &fmt_num(o.bbox.ymax + 1.0))
                    })?;
                    text_el(w, "index", &o.index.to_string())?;
                    for (tag, ids) in [("father", &o.parents), ("children", &o.children)] {
                        if ids.is_empty() {
                            w.create_element(tag).write_empty()?;
                        } else {
                            w.create_element(tag).write_inner_content(|w| {
                                for id in ids {
                                    text_el(w, "num", &id.to_string())?;
                                }
                                Ok(())
                            })?;
                        }
                    }
                    Ok(())
                })?;
            }
            Ok(())
        })
        .map_err(io)?;
    let mut s = String::from_utf8(w.into_inner()).map_err(|e| e.to_string())?;
    s.push('\n');
    Ok(s)
}

/// The grasp file text of a sample: one line per grasp, 8 coordinates then the object
/// index. Every grasp must be positive, tied to an object of the sample and finite.
pub fn grasps_text(sample: &Sample) -> Result<String, String> {
    let mut s = String::new();
    for (i, g) in sample.grasps.iter().enumerate() {
        if !g.positive {
            return Err(format!(
                "grasp {i} is negative: VMRD has positive grasps only"
            ));
        }
        let obj = g
            .object
            .ok_or_else(|| format!("grasp {i} is not tied to an object"))?;
        if sample.object(obj).is_none() {
            return Err(format!(
                "grasp {i} is for object {obj}, which the sample does not have"
            ));
        }
        if !g.corners.iter().all(Point::is_finite) {
            return Err(format!("grasp {i} has non-finite corners"));
        }
        for p in &g.corners {
            let _ = write!(s, "{} {} ", fmt_num(p.x), fmt_num(p.y));
        }
        let _ = writeln!(s, "{obj}");
    }
    Ok(s)
}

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

/// Writes `ImageSets/Main/NAME.txt`, one id per line, atomically.
pub fn write_image_set(root: &Path, set: &ImageSet) -> Result<(), DataError> {
    let path = image_set_path(root, &set.name);
    let mut s = String::new();
    for id in &set.ids {
        if id.is_empty() || id.contains(char::is_whitespace) {
            return Err(DataError::file(&path, format!("bad id {id:?}")));
        }
        s.push_str(id);
        s.push('\n');
    }
    write_atomic_bytes(&path, s.as_bytes())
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const XML: &str = r#"<?xml version="1.0"?>
<annotation>
  <filename>00001.jpg</filename>
  <size><width>64</width><height>48</height><depth>3</depth></size>
  <object>
    <name> Mobile Phone </name>
    <difficult>0</difficult>
    <bndbox><xmin>11</xmin><ymin>21</ymin><xmax>31</xmax><ymax>41</ymax></bndbox>
    <index>1</index>
    <father><num>2</num></father>
    <children/>
  </object>
  <object>
    <name>box</name>
    <bndbox><xmin>1</xmin><ymin>1</ymin><xmax>60.5</xmax><ymax>45</ymax></bndbox>
    <index>2</index>
    <father></father>
    <children><num>1</num></children>
  </object>
</annotation>
"#;

    #[test]
    fn parses_the_spec_layout() {
        let a = parse_annotation(XML, Path::new("a.xml")).unwrap();
        assert_eq!(a.size, Some((64, 48)));
        assert_eq!(a.objects.len(), 2);
        let phone = &a.objects[0];
        assert_eq!(phone.class, 7);
        assert_eq!(phone.bbox, BBox::new(10.0, 20.0, 30.0, 40.0));
        assert_eq!(phone.parents, vec![2]);
        assert!(phone.children.is_empty());
        assert_eq!(a.objects[1].children, vec![1]);
        assert_eq!(a.objects[1].bbox.xmax, 59.5);
        assert!(a.warnings.is_empty());
    }

    fn err(xml: &str) -> DataError {
        parse_annotation(xml, Path::new("bad.xml")).unwrap_err()
    }

    #[test]
    fn annotation_errors_have_lines() {
        let e = err(&XML.replace("<name>box</name>", "<name>spoon</name>"));
        assert_eq!(e.line, Some(14));
        assert!(e.message.contains("unknown class \"spoon\""), "{e}");
        let e = err(&XML.replace("</bndbox>\n    <index>2", "\n    <index>2"));
        assert!(e.message.contains("malformed XML"), "{e}");
        assert!(e.line.is_some());
        let e = err(&XML.replace("<xmax>31</xmax>", "<xmax>3l</xmax>"));
        assert_eq!(e.line, Some(8));
        let e = err(&XML.replace("<num>2</num>", "<num>9</num>"));
        assert!(e.message.contains("no object has index 9"), "{e}");
        assert_eq!(e.line, Some(10));
        let e = err(&XML.replace("<index>2</index>", "<index>1</index>"));
        assert!(e.message.contains("already used"), "{e}");
        let e = err(&XML.replace("<num>2</num>", "<num>1</num>"));
        assert!(e.message.contains("itself"), "{e}");
        let e = err(&XML.replace("<index>1</index>", ""));
        assert!(e.message.contains("without <index>"), "{e}");
        let e = err("<root/>");
        assert!(e.message.contains("expected <annotation>"));
        let e = err(&XML.replace("<xmax>31</xmax>", "<xmax>5</xmax>"));
        assert!(e.message.contains("xmax < xmin"));
    }

    #[test]
    fn one_sided_relation_is_a_warning() {
        let a = parse_annotation(
            &XML.replace("<children><num>1</num></children>", "<children/>"),
            Path::new("a.xml"),
        )
        .unwrap();
        assert_eq!(a.warnings.len(), 1);
        assert_eq!(a.warnings[0].line, Some(10));
        assert_eq!(
            a.warnings[0].message,
            "object 1 lists 2 as father, but 2 does not list 1 as child"
        );
        let a = parse_annotation(
            &XML.replace("<father><num>2</num></father>", "<father/>"),
            Path::new("a.xml"),
        )
        .unwrap();
        assert_eq!(a.warnings.len(), 1);
        assert_eq!(
            a.warnings[0].message,
            "object 2 lists 1 as child, but 1 does not list 2 as father"
        );
    }

    #[test]
    fn grasp_lines() {
        let a = parse_annotation(XML, Path::new("a.xml")).unwrap();
        let p = Path::new("g.txt");
        let text = "1 2 3 4 5 6 7 8 1 mobile phone\r\n\n1 2 3 4 5 6 7 8 2.0\nNaN 2 3 4 5 6 7 8 1\n";
        let g = parse_grasps(text, p, Some(&a.objects)).unwrap();
        assert_eq!(g.grasps.len(), 2);
        assert_eq!(g.grasps[1].object, Some(2));
        assert_eq!(g.grasps[0].corners[3], Point::new(7.0, 8.0));
        assert_eq!(g.dropped_nan_lines, vec![4]);
        let e = parse_grasps("1 2 3 4 5 6 7 8\n", p, None).unwrap_err();
        assert!(e.message.contains("truncated"));
        let e = parse_grasps("1 2 3 4 5 6 7 8 3\n", p, Some(&a.objects)).unwrap_err();
        assert!(e.message.contains("no such object"));
        let e = parse_grasps("1 2 3 4 5 6 7 x 1\n", p, None).unwrap_err();
        assert_eq!(e.line, Some(1));
    }

    #[test]
    fn xml_writer_round_trips() {
        let a = parse_annotation(XML, Path::new("a.xml")).unwrap();
        let s = Sample {
            id: "00001".into(),
            image_path: PathBuf::new(),
            depth_path: None,
            size: a.size,
            objects: a.objects.clone(),
            grasps: vec![],
            object_key: None,
        };
        let classes: Vec<String> = VMRD_CLASSES.iter().map(|c| c.to_string()).collect();
        let xml = annotation_xml(&s, &classes).unwrap();
        let b = parse_annotation(&xml, Path::new("b.xml")).unwrap();
        assert_eq!(a, b);
        let mut bad = s.clone();
        bad.objects[0].class = 99;
        assert!(annotation_xml(&bad, &classes).is_err());
    }

    #[test]
    fn image_sets() {
        let p = Path::new("trainval.txt");
        assert_eq!(
            parse_image_set("00001\r\n\n00002 \n", p).unwrap(),
            vec!["00001", "00002"]
        );
        assert_eq!(parse_image_set("1\n1\n", p).unwrap_err().line, Some(2));
        assert_eq!(parse_image_set("1 2\n", p).unwrap_err().line, Some(1));
    }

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

        #[test]
        fn truncated_or_mutated_annotations_never_panic(cut in 0usize..1200, at in 0usize..1200, c in any::<char>()) {
            let mut s: Vec<char> = XML.chars().collect();
            let n = s.len();
            s[at % n] = c;
            s.truncate(cut.min(n));
            let text: String = s.into_iter().collect();
            let p = Path::new("fuzz");
            let _ = parse_annotation(&text, p);
        }
    }
}
