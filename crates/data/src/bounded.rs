//! Reading whole files with a size limit, so that no input sizes memory by itself: a
//! label file that is a link to an endless stream, or a multi-gigabyte "image", is an
//! error naming the file and the limit, found before the memory is spent.
//!
//! The limits are generous for every real file of these formats (a Cornell point cloud is
//! about 15 MB, a VMRD annotation a few kB, the paper-size network's weights about
//! 250 MB).

use crate::DataError;
use std::io::Read;
use std::path::Path;

/// Largest text file (labels, annotations, point clouds, image sets, configs), bytes.
pub const MAX_TEXT_BYTES: u64 = 256 << 20;
/// Largest image or depth file, bytes.
pub const MAX_IMAGE_FILE_BYTES: u64 = 512 << 20;

/// Reads the whole of `path`, refusing a file (or stream) longer than `max_bytes`.
pub fn read_limited(path: &Path, max_bytes: u64) -> Result<Vec<u8>, DataError> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let too_big = |size: String| {
        DataError::file(
            path,
            format!("{size} is larger than the limit of {max_bytes} bytes for this kind of file"),
        )
    };
    if let Ok(meta) = file.metadata()
        && meta.is_file()
        && meta.len() > max_bytes
    {
        return Err(too_big(format!("the file's {} bytes", meta.len())));
    }
    let mut bytes = Vec::new();
    // One byte past the limit tells a stream that is too long from one that fits.
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| DataError::io(path, e))?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big("the stream".into()));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_past_the_limit_are_refused_naming_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("labels.txt");
        std::fs::write(&p, vec![b'1'; 100]).unwrap();
        assert_eq!(read_limited(&p, 100).unwrap().len(), 100);
        let e = read_limited(&p, 99).unwrap_err().to_string();
        assert!(e.contains("labels.txt") && e.contains("limit of 99"), "{e}");
        assert!(read_limited(&dir.path().join("none"), 10).is_err());
    }

    #[cfg(unix)]
    #[test]
    fn an_endless_stream_stops_at_the_limit() {
        // /dev/zero never ends; the read stops one byte past the limit.
        let t = std::time::Instant::now();
        let e = read_limited(Path::new("/dev/zero"), 1 << 20)
            .unwrap_err()
            .to_string();
        assert!(e.contains("stream") && e.contains("limit"), "{e}");
        assert!(t.elapsed().as_secs_f64() < 5.0);
    }
}
