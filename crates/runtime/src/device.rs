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

/// The device `name` names, checked to compute ([`check`]).
pub fn open(name: &str) -> Result<Device> {
    let device = parse(name)?;
    check(&device, name)?;
    Ok(device)
}

/// The device of `--device` when given, else of `BURN_DEVICE`, else Burn's default (a GPU
/// backend when one is built in, flex otherwise), checked to compute ([`check`]).
pub fn choose(name: Option<&str>) -> Result<Device> {
    if let Some(name) = name {
        return open(name);
    }
    match std::env::var(DEVICE_ENV) {
        Ok(name) if !name.trim().is_empty() => open(&name),
        _ => {
            let device = Device::default();
            check(&device, "the default device")?;
            Ok(device)
        }
    }
}

/// Runs one small kernel on `device` (named `name` in the error): a GPU backend finds its adapter
/// and driver here, so a device that does not exist (`wgpu:7`) or a machine without a Vulkan
/// driver is an error naming the device, not a panic inside the first operation of a run.
pub fn check(device: &Device, name: &str) -> Result<()> {
    if *device == Device::flex() {
        return Ok(());
    }
    // cubecl reports a missing adapter by panicking, on its device thread and then on ours; the
    // panics' texts (any thread's, while the probe runs) become the error instead of the default
    // hook's report.
    let texts = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let sink = texts.clone();
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if let Ok(mut texts) = sink.lock() {
            texts.push(panic_text(info.payload()));
        }
    }));
    let probe = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let t = burn::tensor::Tensor::<1>::from_floats([1.0, 2.0, 3.0], device);
        (t * 2.0).sum().into_scalar::<f32>()
    }));
    std::panic::set_hook(hook);
    let fail = |message: String| RuntimeError::Device {
        name: name.to_string(),
        message,
    };
    match probe {
        Ok(12.0) => Ok(()),
        Ok(sum) => Err(fail(format!(
            "a test kernel on {device:?} summed 2 x [1, 2, 3] to {sum}, not 12"
        ))),
        Err(_) => {
            let texts = texts.lock().map(|t| t.join("; ")).unwrap_or_default();
            Err(fail(format!(
                "{device:?} cannot compute ({texts}); is the device there and its driver \
                 installed (Vulkan: `vulkaninfo --summary` lists the adapters; \
                 VK_DRIVER_FILES picks a driver)?"
            )))
        }
    }
}

/// A panic's message, where it has one.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "a panic without a message".into())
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
        check(&Device::flex(), "flex").unwrap();
    }

    /// A GPU index no machine has is an error naming it when opened, not a panic in a run.
    #[cfg(feature = "wgpu")]
    #[test]
    fn a_gpu_that_is_not_there_is_an_error_naming_it() {
        let e = open("wgpu:4242").unwrap_err().to_string();
        assert!(
            e.contains("wgpu:4242") && e.contains("cannot compute"),
            "{e}"
        );
        eprintln!("{e}");
        // The probe's panic leaves the process able to compute elsewhere.
        check(&Device::flex(), "flex").unwrap();
    }
}
