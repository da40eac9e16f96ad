//! Picking a burn device by name.

use crate::ModelError;
use burn::prelude::Device;

/// Whether this build has burn's wgpu backend (the crate feature `wgpu`), so that a
/// `wgpu...` device name can open a GPU adapter.
pub const WGPU_COMPILED_IN: bool = cfg!(feature = "wgpu");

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
    // burn's runtime panics on first use when the adapter is missing ("Unable to acquire
    // wgpu device: AdapterUnavailable"): the adapters are listed through wgpu first.
    check_adapter(adapter, adapters::found())?;
    Ok(Device::wgpu(match adapter {
        WgpuAdapter::Default => DeviceKind::DefaultDevice,
        WgpuAdapter::Discrete(i) => DeviceKind::DiscreteGpu(i),
        WgpuAdapter::Integrated(i) => DeviceKind::IntegratedGpu(i),
        WgpuAdapter::Virtual(i) => DeviceKind::VirtualGpu(i),
        WgpuAdapter::Cpu => DeviceKind::Cpu,
    }))
}

/// An adapter wgpu found: its graphics API, type and name.
#[cfg_attr(not(feature = "wgpu"), allow(dead_code))]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FoundAdapter {
    /// The graphics API (`Vulkan`, `Gl`, ...).
    pub api: String,
    /// The adapter's kind.
    pub kind: AdapterKind,
    /// The name the driver reports (`NVIDIA H100`, `llvmpipe (LLVM 15.0.7, 256 bits)`).
    pub name: String,
}

/// An adapter's kind, as wgpu reports it.
#[cfg_attr(not(feature = "wgpu"), allow(dead_code))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterKind {
    /// A discrete GPU (`wgpu:N`).
    Discrete,
    /// An integrated GPU (`wgpu:integrated:N`).
    Integrated,
    /// A virtual GPU (`wgpu:virtual:N`).
    Virtual,
    /// A device running on the CPU (`wgpu:cpu`).
    Cpu,
    /// Anything else (not selectable by name).
    Other,
}

/// The `--device` name of each adapter in `found`, in order (`None` for those no name
/// selects).
#[cfg_attr(not(feature = "wgpu"), allow(dead_code))]
fn adapter_names(found: &[FoundAdapter]) -> Vec<Option<String>> {
    let mut seen = [0usize; 5];
    found
        .iter()
        .map(|a| {
            let i = a.kind as usize;
            let n = seen[i];
            seen[i] += 1;
            match a.kind {
                AdapterKind::Discrete => Some(format!("wgpu:{n}")),
                AdapterKind::Integrated => Some(format!("wgpu:integrated:{n}")),
                AdapterKind::Virtual => Some(format!("wgpu:virtual:{n}")),
                AdapterKind::Cpu => (n == 0).then(|| "wgpu:cpu".to_string()),
                AdapterKind::Other => None,
            }
        })
        .collect()
}

/// Checks that `adapter` names one of the adapters in `found` (those of the graphics API
/// burn's runtime settles on); else the error lists them.
#[cfg_attr(not(feature = "wgpu"), allow(dead_code))]
fn check_adapter(adapter: WgpuAdapter, found: &[FoundAdapter]) -> Result<(), String> {
    let count = |k: AdapterKind| found.iter().filter(|a| a.kind == k).count();
    let (wanted, kind, index) = match adapter {
        WgpuAdapter::Default => ("an adapter", None, 0),
        WgpuAdapter::Discrete(i) => ("discrete GPU", Some(AdapterKind::Discrete), i),
        WgpuAdapter::Integrated(i) => ("integrated GPU", Some(AdapterKind::Integrated), i),
        WgpuAdapter::Virtual(i) => ("virtual GPU", Some(AdapterKind::Virtual), i),
        WgpuAdapter::Cpu => ("CPU (software) adapter", Some(AdapterKind::Cpu), 0),
    };
    let available = kind.map_or(found.len(), count);
    if index < available {
        return Ok(());
    }
    let list = if found.is_empty() {
        "wgpu found no adapter on this machine (no Vulkan, DX12 or GL driver answered; \
         Mesa's lavapipe gives wgpu:cpu)"
            .to_string()
    } else {
        let names = adapter_names(found);
        let items: Vec<String> = found
            .iter()
            .zip(names)
            .map(|(a, n)| {
                format!(
                    "{} ({:?} on {}{})",
                    n.unwrap_or_else(|| "-".into()),
                    a.kind,
                    a.api,
                    if a.name.is_empty() {
                        String::new()
                    } else {
                        format!(": {}", a.name)
                    }
                )
            })
            .collect();
        format!("the adapters found: {}", items.join(", "))
    };
    let asked = match kind {
        None => "an adapter".to_string(),
        Some(_) => format!("{wanted} {index}"),
    };
    Err(format!(
        "no such wgpu adapter: asked for {asked}, this machine has {available}; {list}"
    ))
}

/// Listing the adapters through wgpu, as burn's runtime (cubecl-wgpu) picks its graphics
/// API: the first of Vulkan, DX12, GL (Metal on macOS) with a GPU, else the first with
/// any adapter.
#[cfg(feature = "wgpu")]
mod adapters {
    use super::{AdapterKind, FoundAdapter};
    use burn::tensor::wgpu::wgpu;
    use std::sync::OnceLock;

    /// The adapters of the graphics API burn's runtime settles on, listed once a process
    /// (before any wgpu device of this crate is made, so no instance comes and goes beside
    /// the runtime's).
    pub(super) fn found() -> &'static [FoundAdapter] {
        static FOUND: OnceLock<Vec<FoundAdapter>> = OnceLock::new();
        FOUND.get_or_init(list)
    }

    fn block_on<F: std::future::Future>(f: F) -> F::Output {
        let mut f = std::pin::pin!(f);
        let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
        loop {
            if let std::task::Poll::Ready(v) = f.as_mut().poll(&mut cx) {
                return v;
            }
            std::thread::yield_now();
        }
    }

    fn kind(t: wgpu::DeviceType) -> AdapterKind {
        match t {
            wgpu::DeviceType::DiscreteGpu => AdapterKind::Discrete,
            wgpu::DeviceType::IntegratedGpu => AdapterKind::Integrated,
            wgpu::DeviceType::VirtualGpu => AdapterKind::Virtual,
            wgpu::DeviceType::Cpu => AdapterKind::Cpu,
            wgpu::DeviceType::Other => AdapterKind::Other,
        }
    }

    fn probe(api: wgpu::Backend) -> Vec<FoundAdapter> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: api.into(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        block_on(instance.enumerate_adapters(api.into()))
            .iter()
            .map(|a| {
                let info = a.get_info();
                FoundAdapter {
                    api: format!("{:?}", info.backend),
                    kind: kind(info.device_type),
                    name: info.name,
                }
            })
            .collect()
    }

    fn list() -> Vec<FoundAdapter> {
        let chain: &[wgpu::Backend] = if cfg!(target_os = "macos") {
            &[wgpu::Backend::Metal]
        } else {
            &[
                wgpu::Backend::Vulkan,
                wgpu::Backend::Dx12,
                wgpu::Backend::Gl,
            ]
        };
        let mut software = None;
        for &api in chain {
            if !wgpu::Instance::enabled_backend_features().contains(api.into()) {
                continue;
            }
            let found = probe(api);
            if found.iter().any(|a| a.kind != AdapterKind::Cpu) {
                return found;
            }
            if software.is_none() && !found.is_empty() {
                software = Some(found);
            }
        }
        software.unwrap_or_default()
    }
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
    fn a_missing_adapter_is_an_error_listing_those_found() {
        let a = |kind, name: &str| FoundAdapter {
            api: "Vulkan".into(),
            kind,
            name: name.into(),
        };
        let found = [
            a(AdapterKind::Discrete, "GPU zero"),
            a(AdapterKind::Cpu, "llvmpipe"),
            a(AdapterKind::Discrete, "GPU one"),
        ];
        assert!(check_adapter(WgpuAdapter::Discrete(1), &found).is_ok());
        assert!(check_adapter(WgpuAdapter::Cpu, &found).is_ok());
        assert!(check_adapter(WgpuAdapter::Default, &found).is_ok());
        let e = check_adapter(WgpuAdapter::Discrete(99), &found).unwrap_err();
        assert!(e.contains("discrete GPU 99") && e.contains("has 2"), "{e}");
        assert!(
            e.contains("wgpu:0 (Discrete on Vulkan: GPU zero)")
                && e.contains("wgpu:cpu (Cpu on Vulkan: llvmpipe)")
                && e.contains("wgpu:1 (Discrete on Vulkan: GPU one)"),
            "{e}"
        );
        let e = check_adapter(WgpuAdapter::Integrated(0), &found).unwrap_err();
        assert!(e.contains("integrated GPU 0"), "{e}");
        let e = check_adapter(WgpuAdapter::Default, &[]).unwrap_err();
        assert!(e.contains("found no adapter"), "{e}");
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
