//! Picking a burn device by name.

use crate::ModelError;
use burn::prelude::Device;

/// The device for a backend name:
/// - `"flex"`: burn's pure-Rust CPU backend (always available; the default);
/// - `"cuda"` or `"cuda:N"`: NVIDIA GPU `N` (default 0), with the crate feature `cuda`;
/// - `"wgpu"`: the default wgpu adapter (Vulkan / Metal / DX12), with the feature `wgpu`.
///
/// For training, wrap the result with `.autodiff()`. Names are case-insensitive; an unknown
/// name or a backend not compiled in is an error that says which feature to enable.
pub fn device_from_name(name: &str) -> Result<Device, ModelError> {
    let key = name.trim().to_ascii_lowercase();
    let err = |message: String| ModelError::Device {
        name: name.to_string(),
        message,
    };
    let (backend, index) = match key.split_once(':') {
        Some((b, i)) => {
            let i: usize = i
                .parse()
                .map_err(|_| err(format!("{i:?} is not a device index")))?;
            (b.to_string(), Some(i))
        }
        None => (key.clone(), None),
    };
    match backend.as_str() {
        "flex" | "cpu" if index.is_none() => Ok(Device::flex()),
        "cuda" => cuda(index.unwrap_or(0)).map_err(err),
        "wgpu" if index.is_none() => wgpu().map_err(err),
        "flex" | "cpu" | "wgpu" => Err(err(format!("{backend} takes no device index"))),
        _ => Err(err(
            "unknown backend; use flex, cuda, cuda:N or wgpu".to_string()
        )),
    }
}

#[cfg(feature = "cuda")]
fn cuda(index: usize) -> Result<Device, String> {
    Ok(Device::cuda(index))
}

#[cfg(not(feature = "cuda"))]
fn cuda(_index: usize) -> Result<Device, String> {
    Err("this build has no CUDA backend; rebuild mtgrasp with `--features cuda`".into())
}

#[cfg(feature = "wgpu")]
fn wgpu() -> Result<Device, String> {
    Ok(Device::wgpu(burn::prelude::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu() -> Result<Device, String> {
    Err("this build has no wgpu backend; rebuild mtgrasp with `--features wgpu`".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve_or_explain() {
        assert!(device_from_name("flex").is_ok());
        assert!(device_from_name(" FLEX ").is_ok());
        let e = device_from_name("tpu").unwrap_err().to_string();
        assert!(e.contains("unknown backend"), "{e}");
        let e = device_from_name("cuda:x").unwrap_err().to_string();
        assert!(e.contains("device index"), "{e}");
        #[cfg(not(feature = "cuda"))]
        assert!(
            device_from_name("cuda:1")
                .unwrap_err()
                .to_string()
                .contains("features")
        );
    }
}
