//! The annotation XML (`Annotations/NNNNN.xml`, see the module doc of [`super`]): reader
//! and writer.

use crate::text::{fmt_num, parse_f64, parse_index, read_text};
use crate::{DataError, ObjectAnn, Sample, VMRD_CLASSES, class_index};
use mtgrasp_geometry::BBox;
use quick_xml::Writer;
use quick_xml::events::BytesText;
use std::collections::BTreeSet;
use std::path::Path;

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
///
/// Steps: parse the XML and check its root, read `<size>`, parse each `<object>` (class,
/// box, difficult flag, index, relation lists, and its index checked against the objects
/// before it), check that every relation names an object of the file, then warn about
/// relations stated on one side only.
pub fn parse_annotation(text: &str, path: &Path) -> Result<Annotation, DataError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        DataError::at_line(path, e.pos().row as usize, format!("malformed XML: {e}"))
    })?;
    let xml = Xml { doc: &doc, path };
    let root = annotation_root(&xml)?;
    let mut warnings = Vec::new();
    let size = parse_size(&xml, root, &mut warnings)?;
    let objects = parse_objects(&xml, root, &mut warnings)?;
    check_relation_ids(&xml, &objects)?;
    warn_one_sided_relations(&xml, &objects, &mut warnings);
    Ok(Annotation {
        size,
        objects: objects.into_iter().map(|o| o.object).collect(),
        warnings,
    })
}

/// A parsed annotation document and the path its errors name.
struct Xml<'a, 'i> {
    doc: &'a roxmltree::Document<'i>,
    path: &'a Path,
}

impl<'a, 'i> Xml<'a, 'i> {
    /// The line `node` starts on.
    fn line(&self, node: roxmltree::Node) -> usize {
        line_of(self.doc, node)
    }

    /// The finite number written in `node`; `what` names it in errors.
    fn number(&self, node: roxmltree::Node, what: &str) -> Result<f64, DataError> {
        let v = parse_f64(text_of(node), self.path, self.line(node), what)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DataError::at_line(
                self.path,
                self.line(node),
                format!("{what} is not finite"),
            ))
        }
    }

    /// The finite number in the child `<name>` of `parent`, which must exist.
    fn required(&self, parent: roxmltree::Node, name: &str) -> Result<f64, DataError> {
        let node = child(parent, name).ok_or_else(|| {
            DataError::at_line(
                self.path,
                self.line(parent),
                format!("<{}> without <{name}>", parent.tag_name().name()),
            )
        })?;
        self.number(node, name)
    }
}

/// One parsed `<object>`, with the lines of what the checks across objects look at.
struct ParsedObject {
    object: ObjectAnn,
    /// Line of the `<object>` element.
    line: usize,
    /// Line of its `<index>`.
    index_line: usize,
    /// The ids of its `<father>` list, each with its line.
    parents: Vec<IdAtLine>,
    /// The ids of its `<children>` list, each with its line.
    children: Vec<IdAtLine>,
}

/// The root element, which must be `<annotation>`.
fn annotation_root<'a, 'i>(xml: &Xml<'a, 'i>) -> Result<roxmltree::Node<'a, 'i>, DataError> {
    let root = xml.doc.root_element();
    if root.tag_name().name() != "annotation" {
        return Err(DataError::at_line(
            xml.path,
            xml.line(root),
            format!(
                "root element is <{}>, expected <annotation>",
                root.tag_name().name()
            ),
        ));
    }
    Ok(root)
}

/// `<size>` as `(width, height)`: `None` when missing, or zero (with a warning).
fn parse_size(
    xml: &Xml,
    root: roxmltree::Node,
    warnings: &mut Vec<DataError>,
) -> Result<Option<(u32, u32)>, DataError> {
    let Some(s) = child(root, "size") else {
        return Ok(None);
    };
    let (w, h) = (xml.required(s, "width")?, xml.required(s, "height")?);
    if w < 0.0 || h < 0.0 || w.fract() != 0.0 || h.fract() != 0.0 || w > 1e9 || h > 1e9 {
        return Err(DataError::at_line(
            xml.path,
            xml.line(s),
            format!("bad image size {w} x {h}"),
        ));
    }
    if w == 0.0 || h == 0.0 {
        warnings.push(DataError::at_line(
            xml.path,
            xml.line(s),
            "image size is zero; ignored",
        ));
        Ok(None)
    } else {
        Ok(Some((w as u32, h as u32)))
    }
}

/// Most objects one annotation may hold (VMRD has at most 5): the per-object checks
/// compare an object with those before it, so this bounds their cost.
pub const MAX_OBJECTS_PER_IMAGE: usize = 1000;

/// Every `<object>` of the root in file order, each index checked against the objects
/// before it.
fn parse_objects(
    xml: &Xml,
    root: roxmltree::Node,
    warnings: &mut Vec<DataError>,
) -> Result<Vec<ParsedObject>, DataError> {
    let mut objects: Vec<ParsedObject> = Vec::new();
    for obj in root
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "object")
    {
        if objects.len() >= MAX_OBJECTS_PER_IMAGE {
            return Err(DataError::at_line(
                xml.path,
                xml.line(obj),
                format!("more than the limit of {MAX_OBJECTS_PER_IMAGE} objects in one annotation"),
            ));
        }
        let parsed = parse_object(xml, obj, warnings)?;
        check_object_ids(xml, &objects, &parsed)?;
        objects.push(parsed);
    }
    Ok(objects)
}

/// One `<object>`: class, box, difficult flag, index and relation lists.
fn parse_object(
    xml: &Xml,
    obj: roxmltree::Node,
    warnings: &mut Vec<DataError>,
) -> Result<ParsedObject, DataError> {
    let obj_line = xml.line(obj);
    let class = parse_class(xml, obj, obj_line)?;
    let bbox = parse_bndbox(xml, obj, obj_line, warnings)?;
    let difficult = parse_difficult(xml, obj)?;
    let index_node = child(obj, "index")
        .ok_or_else(|| DataError::at_line(xml.path, obj_line, "<object> without <index>"))?;
    let index = parse_index(
        text_of(index_node),
        xml.path,
        xml.line(index_node),
        "<index>",
    )?;
    let parents = parse_ids(xml, obj, "father")?;
    let children = parse_ids(xml, obj, "children")?;
    Ok(ParsedObject {
        object: ObjectAnn {
            index,
            class,
            bbox,
            difficult,
            parents: parents.iter().map(|p| p.0).collect(),
            children: children.iter().map(|c| c.0).collect(),
        },
        line: obj_line,
        index_line: xml.line(index_node),
        parents,
        children,
    })
}

/// The class of an `<object>`: its `<name>`, one of [`VMRD_CLASSES`].
fn parse_class(xml: &Xml, obj: roxmltree::Node, obj_line: usize) -> Result<usize, DataError> {
    let name_node = child(obj, "name")
        .ok_or_else(|| DataError::at_line(xml.path, obj_line, "<object> without <name>"))?;
    let name = text_of(name_node);
    class_index(&VMRD_CLASSES, name).ok_or_else(|| {
        let pos = xml.doc.text_pos_at(name_node.range().start);
        DataError::at_line(
            xml.path,
            pos.row as usize,
            format!(
                "unknown class {name:?} (column {}): not one of the {} VMRD classes",
                pos.col,
                VMRD_CLASSES.len()
            ),
        )
    })
}

/// The `<bndbox>` of an `<object>`, made 0-based; a box of zero width or height is a
/// warning.
fn parse_bndbox(
    xml: &Xml,
    obj: roxmltree::Node,
    obj_line: usize,
    warnings: &mut Vec<DataError>,
) -> Result<BBox, DataError> {
    let bb = child(obj, "bndbox")
        .ok_or_else(|| DataError::at_line(xml.path, obj_line, "<object> without <bndbox>"))?;
    let bbox = BBox::new(
        xml.required(bb, "xmin")? - 1.0,
        xml.required(bb, "ymin")? - 1.0,
        xml.required(bb, "xmax")? - 1.0,
        xml.required(bb, "ymax")? - 1.0,
    );
    if bbox.xmax < bbox.xmin || bbox.ymax < bbox.ymin {
        return Err(DataError::at_line(
            xml.path,
            xml.line(bb),
            "box with xmax < xmin or ymax < ymin",
        ));
    }
    if bbox.xmax == bbox.xmin || bbox.ymax == bbox.ymin {
        warnings.push(DataError::at_line(
            xml.path,
            xml.line(bb),
            "box with zero width or height",
        ));
    }
    Ok(bbox)
}

/// The optional `<difficult>` flag of an `<object>` (an integer, non-zero = difficult).
fn parse_difficult(xml: &Xml, obj: roxmltree::Node) -> Result<bool, DataError> {
    let Some(d) = child(obj, "difficult") else {
        return Ok(false);
    };
    let t = text_of(d);
    match t.parse::<i64>() {
        Ok(v) => Ok(v != 0),
        Err(_) => Err(DataError::at_line(
            xml.path,
            xml.line(d),
            format!("bad <difficult> {t:?}: expected 0 or 1"),
        )),
    }
}

/// The ids in the `<num>` elements of the `<tag>` list (`father` or `children`) of an
/// `<object>`, each with its line; empty when the list is missing.
fn parse_ids(xml: &Xml, obj: roxmltree::Node, tag: &str) -> Result<Vec<IdAtLine>, DataError> {
    let Some(list) = child(obj, tag) else {
        return Ok(Vec::new());
    };
    list.children()
        .filter(|c| c.is_element() && c.tag_name().name() == "num")
        .map(|n| {
            let l = xml.line(n);
            parse_index(text_of(n), xml.path, l, &format!("<{tag}> <num>")).map(|v| (v, l))
        })
        .collect()
}

/// A new object's index must not be used by an earlier object, and it must not be related
/// to itself.
fn check_object_ids(
    xml: &Xml,
    earlier: &[ParsedObject],
    new: &ParsedObject,
) -> Result<(), DataError> {
    let index = new.object.index;
    if let Some(o) = earlier.iter().find(|o| o.object.index == index) {
        return Err(DataError::at_line(
            xml.path,
            new.index_line,
            format!(
                "object index {index} already used by the object at line {}",
                o.line
            ),
        ));
    }
    for &(id, l) in new.parents.iter().chain(&new.children) {
        if id == index {
            return Err(DataError::at_line(
                xml.path,
                l,
                format!("object {index} is related to itself"),
            ));
        }
    }
    Ok(())
}

/// Every id in a `<father>` or `<children>` list must be the index of an object of the
/// file.
fn check_relation_ids(xml: &Xml, objects: &[ParsedObject]) -> Result<(), DataError> {
    let known: BTreeSet<u32> = objects.iter().map(|o| o.object.index).collect();
    for o in objects {
        for (list, tag) in [(&o.parents, "father"), (&o.children, "children")] {
            for &(id, l) in list {
                if !known.contains(&id) {
                    return Err(DataError::at_line(
                        xml.path,
                        l,
                        format!(
                            "object {} lists {id} in <{tag}>, but no object has index {id}",
                            o.object.index
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// A link should be listed at both ends, in the child's `<father>` and the father's
/// `<children>`: a warning for each link listed at one end only.
fn warn_one_sided_relations(xml: &Xml, objects: &[ParsedObject], warnings: &mut Vec<DataError>) {
    type Links = fn(&ObjectAnn) -> &Vec<u32>;
    for o in objects {
        let index = o.object.index;
        for (list, role, other_role, back) in [
            (&o.parents, "father", "child", (|q| &q.children) as Links),
            (&o.children, "child", "father", |q| &q.parents),
        ] {
            for &(id, l) in list {
                if objects
                    .iter()
                    .any(|q| q.object.index == id && !back(&q.object).contains(&index))
                {
                    warnings.push(DataError::at_line(
                        xml.path,
                        l,
                        format!(
                            "object {index} lists {id} as {role}, but {id} does not list {index} as \
                             {other_role}"
                        ),
                    ));
                }
            }
        }
    }
}

/// Reads and parses an annotation file ([`parse_annotation`]).
pub fn read_annotation(path: &Path) -> Result<Annotation, DataError> {
    parse_annotation(&read_text(path)?, path)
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::path::PathBuf;

    pub(crate) const XML: &str = r#"<?xml version="1.0"?>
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

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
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
