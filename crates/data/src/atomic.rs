//! Writing files so that a crash or Ctrl-C never leaves half a file behind.

use crate::DataError;
use std::io::Write;
use std::path::Path;

/// Writes a file atomically: the content goes to a temporary file in the same folder,
/// is flushed to disk, then renamed over `path`. Readers see the old file or the new one,
/// never a part. Creates missing parent folders.
///
/// The file gets the permissions of any file the process creates (`0666` less the umask:
/// `0644` as usual), or, replacing a file, that file's permissions. This is the one atomic
/// writer of the workspace (ONNX export goes through it too).
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), DataError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        if let Ok(meta) = std::fs::metadata(path) {
            file.set_permissions(meta.permissions())?;
        }
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        DataError::io(path, e)
    })
}

/// Checks that `path` can be an output folder: it is a folder, or does not exist yet and
/// the nearest part of it that exists is a folder. Otherwise the error says which part is
/// a file (instead of the system's "File exists" when the folder is made). `flag` names
/// the option or setting in the message (`--out`, `train.out`).
pub fn check_output_folder(path: &Path, flag: &str) -> Result<(), DataError> {
    let Some(existing) = path
        .ancestors()
        .find(|p| !p.as_os_str().is_empty() && p.exists())
    else {
        return Ok(());
    };
    if existing.is_dir() {
        return Ok(());
    }
    let message = if existing == path {
        format!("{flag} must be a folder, and this is a file")
    } else {
        format!(
            "{flag} must be a folder, and {} is a file",
            existing.display()
        )
    };
    Err(DataError::file(path, message))
}

/// [`write_atomic`] for a byte buffer.
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    write_atomic(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_old_file_and_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic_bytes(&p, b"old").unwrap();
        let err = write_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_atomic_bytes(&dir.path().join("sub/b.txt"), b"new").unwrap();
    }

    #[test]
    fn files_get_the_usual_permissions_and_keep_a_replaced_files() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        std::fs::File::create(&plain).unwrap();
        let p = dir.path().join("a.onnx");
        write_atomic_bytes(&p, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions();
        assert_eq!(mode(&p), mode(&plain), "as any file the process creates");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
            write_atomic_bytes(&p, b"y").unwrap();
            assert_eq!(mode(&p).mode() & 0o777, 0o600);
        }
    }

    #[test]
    fn output_folder_check_names_the_file_in_the_way() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f.txt");
        std::fs::write(&file, b"x").unwrap();
        assert!(check_output_folder(dir.path(), "--out").is_ok());
        assert!(check_output_folder(&dir.path().join("new/deeper"), "--out").is_ok());
        let e = check_output_folder(&file, "--out").unwrap_err().to_string();
        assert!(
            e.contains("--out must be a folder, and this is a file"),
            "{e}"
        );
        let e = check_output_folder(&file.join("run"), "train.out")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("train.out must be a folder") && e.contains("f.txt is a file"),
            "{e}"
        );
    }
}
