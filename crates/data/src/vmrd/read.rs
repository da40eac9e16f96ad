//! Loading a whole VMRD folder, strict and checked.

use super::{
    ANNOTATIONS_DIR, IMAGE_SETS_DIR, annotation_path, depth_path, grasp_path, image_path,
    image_set_names, image_set_path, parse_image_set, read_annotation, read_grasps,
};
use crate::report::LoadReport;
use crate::text::{content_lines, read_text};
use crate::{DataError, Dataset, DatasetFormat, Sample, VMRD_CLASSES};
use std::collections::BTreeSet;
use std::path::Path;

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
/// returned. Which ids are in which image set: [`read_image_set`](super::read_image_set).
pub fn load(root: &Path) -> Result<Dataset, DataError> {
    load_checked(root)?.into_result()
}
