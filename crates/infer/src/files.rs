//! The files around a prediction, in one place: which images a path names, each image's
//! id, where its depth image is, the image of a predictions record, and the names and
//! atomic writes of the pictures and plans made from them. `mtgrasp predict`, `plan`,
//! `draw` and `data show` all go through here.
//!
//! Image ids are file stems, with Cornell's `r` suffix removed (`pcd0100r.png` is
//! `pcd0100`, the id its labels use), so that `mtgrasp eval` matches them to a data set.

use crate::InferError;
use mtgrasp_data::image_io::RgbImage;
use mtgrasp_model::colour_image;
use mtgrasp_scene::draw::encode_png;
use std::path::{Path, PathBuf};

/// The id of an image file: its stem, without Cornell's trailing `r` (`pcdNNNNr`).
pub fn image_id(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let b = stem.as_bytes();
    let cornell = b.len() == 8
        && stem.starts_with("pcd")
        && b[3..7].iter().all(u8::is_ascii_digit)
        && b[7] == b'r';
    if cornell { stem[..7].to_string() } else { stem }
}

/// The images `path` names: the file itself, or the `.png` / `.jpg` / `.jpeg` files of a
/// folder, sorted by name.
pub fn list_images(path: &Path) -> Result<Vec<PathBuf>, InferError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    if !path.is_dir() {
        return Err(InferError::file(path, "no such image file or folder"));
    }
    let rd = std::fs::read_dir(path).map_err(|e| InferError::file(path, e.to_string()))?;
    let mut out: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                })
        })
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(InferError::file(
            path,
            "no .png / .jpg / .jpeg image in this folder",
        ));
    }
    Ok(out)
}

/// The depth file of image `id` in folder `dir`: the first of `IDd.tiff` (Cornell),
/// `ID.png`, `ID.tiff`, `ID.tif`, `Depth/ID.png` (VMRD layout), `ID.txt` (a Cornell point
/// cloud) that exists; the error lists what was tried.
pub fn find_depth(dir: &Path, id: &str) -> Result<PathBuf, InferError> {
    let names = [
        format!("{id}d.tiff"),
        format!("{id}.png"),
        format!("{id}.tiff"),
        format!("{id}.tif"),
        format!("Depth/{id}.png"),
        format!("{id}.txt"),
    ];
    names
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            InferError::file(
                dir,
                format!("no depth image for {id:?} (tried {})", names.join(", ")),
            )
        })
}

/// The files that may hold the image of sample `id` under `dir`, in the order they are
/// tried: `dir` may be a data set root or its image folder. Cornell names images
/// `pcdNNNNr.png` next to the labels; VMRD keeps `JPEGImages/NNNNN.jpg` under the root.
pub fn image_candidates(dir: &Path, id: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for folder in [dir.to_path_buf(), dir.join("JPEGImages")] {
        for name in [
            format!("{id}.png"),
            format!("{id}.jpg"),
            format!("{id}.jpeg"),
            format!("{id}r.png"),
        ] {
            out.push(folder.join(name));
        }
    }
    out
}

/// The image of sample `id` under `dir` (see [`image_candidates`]), or an error naming
/// the sample, the folder and the names tried.
pub fn find_image(dir: &Path, id: &str) -> Result<PathBuf, InferError> {
    let candidates = image_candidates(dir, id);
    if let Some(p) = candidates.iter().find(|p| p.is_file()) {
        return Ok(p.clone());
    }
    let names: Vec<String> = candidates
        .iter()
        .filter_map(|p| p.strip_prefix(dir).ok())
        .map(|p| p.display().to_string())
        .collect();
    Err(InferError::file(
        dir,
        format!("no image for \"{id}\" (tried {})", names.join(", ")),
    ))
}

/// Decodes a colour image for the network: `(image, note)`. An alpha channel is dropped
/// with a note; a grey image is refused (the network was trained on colour); a missing
/// or corrupt file is an error naming it.
pub fn load_colour(path: &Path) -> Result<(RgbImage, Option<String>), InferError> {
    let img = mtgrasp_data::image_io::load_image(path)?;
    let note = img
        .color()
        .has_alpha()
        .then(|| "alpha channel dropped (the network takes RGB)".to_string());
    let rgb = colour_image(&img).map_err(|e| InferError::file(path, e.to_string()))?;
    Ok((rgb, note))
}

/// A file-name stem for the outputs of sample `id`, with path separators and other
/// characters unsafe in file names replaced by `_`.
fn safe_stem(id: &str) -> String {
    let safe: String = id
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let safe = safe.trim_start_matches('.');
    if safe.is_empty() {
        "_".to_string()
    } else {
        safe.to_string()
    }
}

/// The file name of the drawing of sample `id`: `ID.png` (unsafe characters as `_`).
pub fn picture_file_name(id: &str) -> String {
    format!("{}.png", safe_stem(id))
}

/// The file name of the pick plan of sample `id`: `ID.plan.json`.
pub fn plan_file_name(id: &str) -> String {
    format!("{}.plan.json", safe_stem(id))
}

/// Writes an image as a PNG file atomically (encoded in memory, then written to a
/// temporary file renamed over `path`); creates missing folders.
pub fn save_png(path: &Path, img: &RgbImage) -> Result<(), InferError> {
    let bytes =
        encode_png(img).map_err(|e| InferError::file(path, format!("PNG encoding failed: {e}")))?;
    mtgrasp_data::atomic::write_atomic_bytes(path, &bytes)?;
    Ok(())
}

/// Writes `value` as pretty JSON atomically.
pub fn save_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), InferError> {
    let json =
        serde_json::to_vec_pretty(value).map_err(|e| InferError::file(path, e.to_string()))?;
    mtgrasp_data::atomic::write_atomic_bytes(path, &json)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_drop_cornells_r_only() {
        assert_eq!(image_id(Path::new("/x/pcd0100r.png")), "pcd0100");
        assert_eq!(image_id(Path::new("01076.jpg")), "01076");
        assert_eq!(image_id(Path::new("pcd01r.png")), "pcd01r");
        assert_eq!(image_id(Path::new("colour.png")), "colour");
    }

    #[test]
    fn grey_images_are_refused_and_alpha_is_noted() {
        let dir = tempfile::tempdir().unwrap();
        let grey = dir.path().join("grey.png");
        image::GrayImage::new(8, 8).save(&grey).unwrap();
        let e = load_colour(&grey).unwrap_err().to_string();
        assert!(e.contains("grey.png") && e.contains("channel"), "{e}");
        let rgba = dir.path().join("rgba.png");
        image::RgbaImage::new(8, 8).save(&rgba).unwrap();
        let (img, note) = load_colour(&rgba).unwrap();
        assert_eq!(img.dimensions(), (8, 8));
        assert!(note.unwrap().contains("alpha"));
        let bad = dir.path().join("bad.png");
        std::fs::write(&bad, b"not a png").unwrap();
        assert!(
            load_colour(&bad)
                .unwrap_err()
                .to_string()
                .contains("bad.png")
        );
    }

    #[test]
    fn depth_lookup_lists_what_it_tried() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("pcd0100d.tiff"), b"x").unwrap();
        assert_eq!(
            find_depth(dir.path(), "pcd0100").unwrap(),
            dir.path().join("pcd0100d.tiff")
        );
        let e = find_depth(dir.path(), "01076").unwrap_err().to_string();
        assert!(
            e.contains("01076.png") && e.contains("Depth/01076.png"),
            "{e}"
        );
    }

    #[test]
    fn folders_list_colour_images_only() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["b.jpg", "a.png", "pcd0100d.tiff", "notes.txt"] {
            std::fs::write(dir.path().join(n), b"x").unwrap();
        }
        let l = list_images(dir.path()).unwrap();
        let names: Vec<_> = l
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.png", "b.jpg"]);
        assert!(list_images(&dir.path().join("missing")).is_err());
    }

    #[test]
    fn images_are_found_in_a_root_or_its_image_folder() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("JPEGImages")).unwrap();
        std::fs::write(dir.path().join("JPEGImages/00001.jpg"), b"x").unwrap();
        std::fs::write(dir.path().join("pcd0100r.png"), b"x").unwrap();
        assert_eq!(
            find_image(dir.path(), "00001").unwrap(),
            dir.path().join("JPEGImages/00001.jpg")
        );
        assert_eq!(
            find_image(dir.path(), "pcd0100").unwrap(),
            dir.path().join("pcd0100r.png")
        );
        let e = find_image(dir.path(), "7").unwrap_err().to_string();
        assert!(e.contains("\"7\"") && e.contains("JPEGImages/7.jpg"), "{e}");
    }

    #[test]
    fn output_names_are_safe() {
        assert_eq!(picture_file_name("pcd0100"), "pcd0100.png");
        assert_eq!(picture_file_name("../a/b"), "_a_b.png");
        assert_eq!(picture_file_name(""), "_.png");
        assert_eq!(plan_file_name("01076"), "01076.plan.json");
    }
}
