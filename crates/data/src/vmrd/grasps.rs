//! Grasp files (`Grasps/NNNNN.txt`, see the module doc of [`super`]): reader and writer.

use crate::text::{content_lines, fields, fmt_num, parse_f64, parse_index, read_text};
use crate::{DataError, GraspAnn, ObjectAnn, Sample};
use mtgrasp_geometry::Point;
use std::fmt::Write as _;
use std::path::Path;

/// The grasps of one grasp file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraspFile {
    /// Grasps in file order, all positive, each tied to its object index.
    pub grasps: Vec<GraspAnn>,
    /// Lines (1-based) of grasps dropped because a corner was `NaN`.
    pub dropped_nan_lines: Vec<usize>,
}

/// Most grasps one grasp file may hold (VMRD has a few dozen an image).
pub const MAX_GRASPS_PER_FILE: usize = 100_000;

/// Parses a grasp file: one grasp per line, `x1 y1 ... x4 y4 OBJ_INDEX`, extra tokens
/// ignored. When `objects` is given, OBJ_INDEX must be one of them (an error at the line
/// otherwise). `path` names the file in errors.
pub fn parse_grasps(
    text: &str,
    path: &Path,
    objects: Option<&[ObjectAnn]>,
) -> Result<GraspFile, DataError> {
    let mut out = GraspFile::default();
    let known: Option<std::collections::BTreeSet<u32>> =
        objects.map(|objs| objs.iter().map(|o| o.index).collect());
    for (line, content) in content_lines(text) {
        if out.grasps.len() + out.dropped_nan_lines.len() >= MAX_GRASPS_PER_FILE {
            return Err(DataError::at_line(
                path,
                line,
                format!("more than the limit of {MAX_GRASPS_PER_FILE} grasps in one file"),
            ));
        }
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
        if let Some(known) = &known
            && !known.contains(&object)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vmrd::annotation::tests::XML;
    use crate::vmrd::parse_annotation;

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
}
