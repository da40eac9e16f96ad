//! Picking a burn device by name.

use crate::ModelError;
use burn::prelude::Device;

/// Which wgpu adapter a `wgpu...` device name asks for (burn's [`burn::prelude::DeviceKind`],
/// kept here so that the parsing is tested in builds without the `wgpu` feature).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WgpuAdapter {
    /// `wgpu`: the adapter wgpu ranks best (a high-power GPU first), or the one named by
    /// the environment variable `CUBECL_WGPU_DEFAULT_DEVICE` (for example `Cpu` or
    /// `DiscreteGpu(1)`).
    Default,
    /// `wgpu:N` or `wgpu:discrete:N`: the `N`-th discrete GPU.
    Discrete(usize),
    /// `wgpu:integrated` or `wgpu:integrated:N`: the `N`-th integrated GPU (default 0).
    Integrated(usize),
    /// `wgpu:virtual` or `wgpu:virtual:N`: the `N`-th virtual GPU (default 0).
    Virtual(usize),
    /// `wgpu:cpu`: a Vulkan device that runs on the CPU, such as Mesa's lavapipe (what the
    /// tests use on machines without a GPU; its speed means nothing).
    Cpu,
}

/// The device for a backend name:
/// - `"flex"` (or `"cpu"`): burn's pure-Rust CPU backend (always available; the default);
/// - `"cuda"` or `"cuda:N"`: NVIDIA GPU `N` (default 0), with the crate feature `cuda`;
/// - `"wgpu"`, `"wgpu:N"`, `"wgpu:discrete:N"`, `"wgpu:integrated[:N]"`,
///   `"wgpu:virtual[:N]"`, `"wgpu:cpu"`: a wgpu adapter (Vulkan / Metal / DX12), with the
///   feature `wgpu`; see [`WgpuAdapter`].
///
/// For training, wrap the result with `.autodiff()`. Names are case-insensitive; an unknown
/// name or a backend not compiled in is an error that says which feature to enable.
pub fn device_from_name(name: &str) -> Result<Device, ModelError> {
    let key = name.trim().to_ascii_lowercase();
    let err = |message: String| ModelError::Device {
        name: name.to_string(),
        message,
    };
    let mut parts = key.split(':');
    let backend = parts.next().unwrap_or_default();
    let rest: Vec<&str> = parts.collect();
    let index = |s: &str| -> Result<usize, ModelError> {
        s.parse()
            .map_err(|_| err(format!("{s:?} is not a device index")))
    };
    match (backend, rest.as_slice()) {
        ("flex" | "cpu", []) => Ok(Device::flex()),
        ("flex" | "cpu", _) => Err(err(format!("{backend} takes no device index"))),
        ("cuda", []) => cuda(0).map_err(err),
        ("cuda", [i]) => cuda(index(i)?).map_err(err),
        ("wgpu", rest) => wgpu(parse_wgpu_adapter(rest).map_err(err)?).map_err(err),
        _ => Err(err(
            "unknown backend; use flex, cuda, cuda:N, wgpu, wgpu:N, wgpu:integrated or wgpu:cpu"
                .to_string(),
        )),
    }
}

/// The adapter named by the parts of a `wgpu:...` name after `wgpu`.
fn parse_wgpu_adapter(rest: &[&str]) -> Result<WgpuAdapter, String> {
    let index = |s: &str| -> Result<usize, String> {
        s.parse()
            .map_err(|_| format!("{s:?} is not a device index"))
    };
    Ok(match rest {
        [] => WgpuAdapter::Default,
        ["cpu"] => WgpuAdapter::Cpu,
        ["discrete"] => WgpuAdapter::Discrete(0),
        ["discrete", i] => WgpuAdapter::Discrete(index(i)?),
        ["integrated"] => WgpuAdapter::Integrated(0),
        ["integrated", i] => WgpuAdapter::Integrated(index(i)?),
        ["virtual"] => WgpuAdapter::Virtual(0),
        ["virtual", i] => WgpuAdapter::Virtual(index(i)?),
        [i] if i.parse::<usize>().is_ok() => WgpuAdapter::Discrete(index(i)?),
        _ => {
            return Err(format!(
                "unknown wgpu adapter {:?}; use wgpu, wgpu:N, wgpu:discrete:N, \
                 wgpu:integrated[:N], wgpu:virtual[:N] or wgpu:cpu",
                rest.join(":")
            ));
        }
    })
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
fn wgpu(adapter: WgpuAdapter) -> Result<Device, String> {
    use burn::prelude::DeviceKind;
    Ok(Device::wgpu(match adapter {
        WgpuAdapter::Default => DeviceKind::DefaultDevice,
        WgpuAdapter::Discrete(i) => DeviceKind::DiscreteGpu(i),
        WgpuAdapter::Integrated(i) => DeviceKind::IntegratedGpu(i),
        WgpuAdapter::Virtual(i) => DeviceKind::VirtualGpu(i),
        WgpuAdapter::Cpu => DeviceKind::Cpu,
    }))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu(_adapter: WgpuAdapter) -> Result<Device, String> {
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
        let e = device_from_name("flex:1").unwrap_err().to_string();
        assert!(e.contains("no device index"), "{e}");
        let e = device_from_name("wgpu:tpu").unwrap_err().to_string();
        assert!(e.contains("unknown wgpu adapter"), "{e}");
        #[cfg(not(feature = "cuda"))]
        assert!(
            device_from_name("cuda:1")
                .unwrap_err()
                .to_string()
                .contains("features")
        );
        #[cfg(not(feature = "wgpu"))]
        assert!(
            device_from_name("wgpu:cpu")
                .unwrap_err()
                .to_string()
                .contains("--features wgpu")
        );
    }

    #[test]
    fn wgpu_adapters_parse() {
        let p = |s: &str| parse_wgpu_adapter(&s.split(':').collect::<Vec<_>>()[1..]);
        assert_eq!(p("wgpu"), Ok(WgpuAdapter::Default));
        assert_eq!(p("wgpu:cpu"), Ok(WgpuAdapter::Cpu));
        assert_eq!(p("wgpu:1"), Ok(WgpuAdapter::Discrete(1)));
        assert_eq!(p("wgpu:discrete:2"), Ok(WgpuAdapter::Discrete(2)));
        assert_eq!(p("wgpu:integrated"), Ok(WgpuAdapter::Integrated(0)));
        assert_eq!(p("wgpu:virtual:3"), Ok(WgpuAdapter::Virtual(3)));
        assert!(p("wgpu:discrete:x").is_err());
        assert!(p("wgpu:cpu:0").is_err());
    }
}
