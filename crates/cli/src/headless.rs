//! A private `XDG_RUNTIME_DIR` for builds with the wgpu backend run outside a desktop
//! session, so that Mesa stays quiet.
//!
//! Mesa's Vulkan device-select layer (an implicit layer every Mesa driver installs) asks
//! the Wayland compositor which GPU is the default one whenever an instance enumerates its
//! adapters, and wgpu always enables `VK_KHR_wayland_surface` when the driver offers it.
//! Without `XDG_RUNTIME_DIR`, libwayland then prints "error: XDG_RUNTIME_DIR is invalid or
//! not set in the environment." twice per enumeration (six lines for one `predict --device
//! wgpu:cpu`). No wgpu or burn setting avoids it; only the environment does. With a
//! private, empty runtime folder libwayland finds no compositor socket and says nothing,
//! which is the truth of a headless shell: there is no session to ask.
//!
//! This is the one place the workspace allows `unsafe`: setting an environment variable is
//! unsafe in Rust 2024 because another thread may read the environment at the same time.
//! [`quiet_mesa_without_session`] runs first thing in `main`, before any thread exists.

use std::path::{Path, PathBuf};

/// Sets `XDG_RUNTIME_DIR` to a private folder (`$TMPDIR/mtgrasp-runtime-UID`, mode 0700,
/// owned by this user, the convention Qt follows for the same case) when this build has the
/// wgpu backend, the variable is missing or not an absolute path, and no Wayland display
/// is named. Anything else (a desktop session, a flex-only build, a folder that is not
/// ours) leaves the environment as it is.
///
/// Must run before any thread of the process starts.
#[allow(unsafe_code)]
pub(crate) fn quiet_mesa_without_session() {
    if !mtgrasp_model::WGPU_COMPILED_IN || has_session() {
        return;
    }
    if let Some(dir) = private_runtime_dir(&std::env::temp_dir()) {
        // SAFETY: called as the first statement of `main`, while this process has one
        // thread; nothing reads the environment concurrently.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", dir) };
    }
}

/// Whether the environment already says where a session's runtime folder or Wayland
/// display is.
fn has_session() -> bool {
    std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|v| Path::new(&v).is_absolute())
        || std::env::var_os("WAYLAND_DISPLAY").is_some()
}

/// `parent/mtgrasp-runtime-UID`, made if missing; `None` unless it is a real folder (not a
/// link) of this user that nobody else may read or write.
#[cfg(unix)]
fn private_runtime_dir(parent: &Path) -> Option<PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let uid = std::fs::metadata("/proc/self").ok()?.uid();
    let dir = parent.join(format!("mtgrasp-runtime-{uid}"));
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(_) => return None,
    }
    let meta = std::fs::symlink_metadata(&dir).ok()?;
    (meta.is_dir() && meta.uid() == uid && meta.mode() & 0o077 == 0).then_some(dir)
}

#[cfg(not(unix))]
fn private_runtime_dir(_parent: &Path) -> Option<PathBuf> {
    None
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn the_runtime_folder_is_private_and_reused() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = private_runtime_dir(tmp.path()).expect("made");
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700);
        assert_eq!(private_runtime_dir(tmp.path()), Some(dir));
    }

    #[test]
    fn a_folder_others_can_open_or_a_link_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = private_runtime_dir(tmp.path()).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        assert_eq!(private_runtime_dir(tmp.path()), None);

        let other = tempfile::tempdir().unwrap();
        let linked = private_runtime_dir(other.path()).unwrap();
        std::fs::remove_dir(&linked).unwrap();
        std::os::unix::fs::symlink(tmp.path(), &linked).unwrap();
        assert_eq!(private_runtime_dir(other.path()), None);
    }
}
