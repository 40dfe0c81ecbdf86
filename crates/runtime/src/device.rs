//! The device a run computes on: `flex` (Burn's pure-Rust CPU backend), `wgpu[:N]` / `vulkan[:N]`
//! (Vulkan, Metal or DX12 through cubecl; `:cpu` for a software adapter such as lavapipe) and
//! `cuda[:N]`, each only where its cargo feature is built in. `--device` names one;
//! `BURN_DEVICE` is the default.

use burn::prelude::Device;

use crate::error::{Result, RuntimeError};

/// The environment variable naming the default device.
pub const DEVICE_ENV: &str = "BURN_DEVICE";

/// The backends this binary was built with, in words.
pub fn built_in() -> Vec<&'static str> {
    let mut names = vec!["flex"];
    if cfg!(feature = "wgpu") {
        names.push("wgpu");
    }
    if cfg!(feature = "vulkan") {
        names.push("vulkan");
    }
    if cfg!(feature = "cuda") {
        names.push("cuda");
    }
    names
}

/// The device `name` names (`flex`, `wgpu`, `wgpu:1`, `wgpu:cpu`, `vulkan:0`, `cuda:0`, ...).
pub fn parse(name: &str) -> Result<Device> {
    let bad = |message: String| RuntimeError::Device {
        name: name.to_string(),
        message,
    };
    let (backend, index) = match name.trim().split_once(':') {
        Some((b, i)) => (b, Some(i)),
        None => (name.trim(), None),
    };
    let index = |allow_cpu: bool| -> Result<Selector> {
        match index {
            None => Ok(Selector::Default),
            Some("cpu") if allow_cpu => Ok(Selector::Cpu),
            Some(i) => i.parse::<usize>().map(Selector::Index).map_err(|_| {
                bad(format!(
                    "`{i}` is not a device index (a number{})",
                    if allow_cpu { ", or `cpu`" } else { "" }
                ))
            }),
        }
    };
    let not_built = |feature: &str| {
        bad(format!(
            "this binary was built without the `{feature}` backend (built in: {}); rebuild with \
             `--features {feature}`",
            built_in().join(", ")
        ))
    };
    match backend {
        "flex" | "cpu" => match index(false)? {
            Selector::Default | Selector::Index(0) => Ok(Device::flex()),
            _ => Err(bad("flex has a single device".into())),
        },
        "wgpu" => {
            let selector = index(true)?;
            #[cfg(feature = "wgpu")]
            return Ok(Device::wgpu(selector.kind()));
            #[cfg(not(feature = "wgpu"))]
            {
                let _ = selector;
                Err(not_built("wgpu"))
            }
        }
        "vulkan" => {
            let selector = index(true)?;
            #[cfg(feature = "vulkan")]
            return Ok(Device::vulkan(selector.kind()));
            #[cfg(not(feature = "vulkan"))]
            {
                let _ = selector;
                Err(not_built("vulkan"))
            }
        }
        "cuda" => {
            let selector = index(false)?;
            #[cfg(feature = "cuda")]
            return Ok(match selector {
                Selector::Index(i) => Device::cuda(i),
                _ => Device::cuda(burn::tensor::DeviceIndex::Default),
            });
            #[cfg(not(feature = "cuda"))]
            {
                let _ = selector;
                Err(not_built("cuda"))
            }
        }
        other => Err(bad(format!(
            "unknown backend `{other}`; known: flex, wgpu[:N|:cpu], vulkan[:N|:cpu], cuda[:N] \
             (built in: {})",
            built_in().join(", ")
        ))),
    }
}

/// The device of `--device` when given, else of `BURN_DEVICE`, else Burn's default (a GPU
/// backend when one is built in, flex otherwise).
pub fn choose(name: Option<&str>) -> Result<Device> {
    if let Some(name) = name {
        return parse(name);
    }
    match std::env::var(DEVICE_ENV) {
        Ok(name) if !name.trim().is_empty() => parse(&name),
        _ => Ok(Device::default()),
    }
}

/// Which device of a backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Selector {
    /// The backend's own choice.
    Default,
    /// A software (CPU) adapter.
    Cpu,
    /// The N-th device.
    Index(usize),
}

#[cfg(any(feature = "wgpu", feature = "vulkan"))]
impl Selector {
    /// The cubecl device kind: the N-th discrete GPU, the CPU adapter, or the best one found.
    fn kind(self) -> burn::tensor::DeviceKind {
        use burn::tensor::DeviceKind;
        match self {
            Self::Default => DeviceKind::DefaultDevice,
            Self::Cpu => DeviceKind::Cpu,
            Self::Index(i) => DeviceKind::DiscreteGpu(i),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flex_parses_and_bad_names_say_what_is_wrong() {
        assert_eq!(parse("flex").unwrap(), Device::flex());
        assert_eq!(parse("flex:0").unwrap(), Device::flex());
        let e = parse("flex:3").unwrap_err().to_string();
        assert!(e.contains("single device"), "{e}");
        let e = parse("tpu").unwrap_err().to_string();
        assert!(e.contains("unknown backend `tpu`"), "{e}");
        let e = parse("wgpu:x").unwrap_err().to_string();
        assert!(e.contains("not a device index"), "{e}");
        if !cfg!(feature = "cuda") {
            let e = parse("cuda:0").unwrap_err().to_string();
            assert!(e.contains("without the `cuda` backend"), "{e}");
        }
    }
}
