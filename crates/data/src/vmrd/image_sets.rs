//! Image-set files (`ImageSets/Main/NAME.txt`, one id per line): reader and writer.

use super::{IMAGE_SETS_DIR, image_set_path};
use crate::DataError;
use crate::atomic::write_atomic_bytes;
use crate::text::{content_lines, read_text};
use std::collections::BTreeMap;
use std::path::Path;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
