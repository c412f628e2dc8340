//! Where burn computes: the `--device` names, what a build offers, and the adapters a
//! machine has.
//!
//! A [`DeviceSpec`] is written `flex`, `ndarray`, `wgpu[:N]`, `vulkan[:N]` or
//! `cuda[:N]`. For `wgpu` and `vulkan`, `N` counts the adapters [`survey`] lists for
//! that API (the order wgpu enumerates them, so `idrag devices` shows the numbers);
//! without it burn picks the best adapter. Each GPU backend exists only in a build
//! with its cargo feature; a build without it refuses the name and says which
//! feature to enable. Only the fused CPU kernels (meshing, rendering, edits, the
//! fused training engine, Levenberg–Marquardt fits) do not run on a device.

use crate::{AppError, Result};
use burn::tensor::Device;
use std::fmt;
use std::str::FromStr;

/// The `WAYLAND_DISPLAY` a process should set, before any device survey, when its
/// environment names no Wayland session (neither `XDG_RUNTIME_DIR` nor
/// `WAYLAND_DISPLAY`): Mesa's Vulkan driver asks libwayland for a display at every
/// survey, which then prints "error: XDG_RUNTIME_DIR is invalid or not set" (four
/// times a training on wgpu). An absolute path where no display is says the same
/// silently: libwayland takes it as the socket itself, without the runtime
/// directory. Front ends set it (the CLI before any thread starts, Python through
/// `os.environ`).
pub fn absent_wayland_display() -> Option<&'static str> {
    let session = ["XDG_RUNTIME_DIR", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    (!session).then_some("/nonexistent/idrag-no-wayland-display")
}

/// A burn backend and, for GPUs, which adapter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DeviceSpec {
    /// burn's pure-Rust CPU backend (the default, fastest here).
    #[default]
    Flex,
    /// The deprecated `ndarray` CPU backend (cargo feature `ndarray`).
    Ndarray,
    /// wgpu on the platform's graphics API (Vulkan, Metal or DX12; feature `wgpu`).
    Wgpu(Option<usize>),
    /// wgpu pinned to Vulkan (feature `vulkan`).
    Vulkan(Option<usize>),
    /// An NVIDIA GPU through CUDA (feature `cuda`).
    Cuda(usize),
}

/// The names `--device` takes, for messages.
pub const DEVICE_NAMES: &str = "flex, ndarray, wgpu[:N], vulkan[:N] or cuda[:N]";

impl FromStr for DeviceSpec {
    type Err = AppError;

    fn from_str(text: &str) -> Result<Self> {
        let (name, index) = match text.split_once(':') {
            Some((name, n)) => {
                // Digits only: `usize::from_str` also takes a sign (`+1`).
                let digits = !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit());
                let index = n.parse::<usize>().ok().filter(|_| digits).ok_or_else(|| {
                    AppError::Invalid(format!(
                        "device `{text}`: `{n}` is not an adapter number (0, 1, …; `idrag devices` lists them)"
                    ))
                })?;
                (name, Some(index))
            }
            None => (text, None),
        };
        let spec = match (name.to_ascii_lowercase().as_str(), index) {
            ("flex", None) => DeviceSpec::Flex,
            ("ndarray", None) => DeviceSpec::Ndarray,
            ("wgpu", i) => DeviceSpec::Wgpu(i),
            ("vulkan", i) => DeviceSpec::Vulkan(i),
            ("cuda", i) => DeviceSpec::Cuda(i.unwrap_or(0)),
            ("flex" | "ndarray", Some(_)) => {
                return Err(AppError::Invalid(format!(
                    "device `{text}`: `{name}` is the one CPU device and takes no number"
                )));
            }
            _ => {
                return Err(AppError::Invalid(format!(
                    "device `{text}` is not one of {DEVICE_NAMES}"
                )));
            }
        };
        Ok(spec)
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (name, index) = match *self {
            DeviceSpec::Flex => ("flex", None),
            DeviceSpec::Ndarray => ("ndarray", None),
            DeviceSpec::Wgpu(i) => ("wgpu", i),
            DeviceSpec::Vulkan(i) => ("vulkan", i),
            DeviceSpec::Cuda(i) => ("cuda", Some(i)),
        };
        match index {
            Some(i) => write!(f, "{name}:{i}"),
            None => f.write_str(name),
        }
    }
}

/// Several devices, written `wgpu:0,wgpu:1` (`--devices`).
pub fn parse_devices(text: &str) -> Result<Vec<DeviceSpec>> {
    let specs = text
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<Vec<DeviceSpec>>>()?;
    if specs.is_empty() {
        return Err(AppError::input("devices", "is an empty list"));
    }
    Ok(specs)
}

impl DeviceSpec {
    /// Whether this is a CPU backend (what the fused kernels also run on).
    pub fn is_cpu(self) -> bool {
        matches!(self, DeviceSpec::Flex | DeviceSpec::Ndarray)
    }

    /// The cargo feature a build needs for this device.
    pub fn feature(self) -> Option<&'static str> {
        match self {
            DeviceSpec::Flex => None,
            DeviceSpec::Ndarray => Some("ndarray"),
            DeviceSpec::Wgpu(_) => Some("wgpu"),
            DeviceSpec::Vulkan(_) => Some("vulkan"),
            DeviceSpec::Cuda(_) => Some("cuda"),
        }
    }

    /// Whether this build has the backend.
    pub fn built(self) -> bool {
        match self {
            DeviceSpec::Flex => true,
            DeviceSpec::Ndarray => cfg!(feature = "ndarray"),
            DeviceSpec::Wgpu(_) => cfg!(feature = "wgpu"),
            DeviceSpec::Vulkan(_) => cfg!(feature = "vulkan"),
            DeviceSpec::Cuda(_) => cfg!(feature = "cuda"),
        }
    }

    /// The device, brought up (a GPU that is missing is an error here, not a panic at
    /// the first tensor); `autodiff` wraps it for training and fitting.
    pub fn device(self, autodiff: bool) -> Result<Device> {
        if !self.built() {
            return Err(AppError::Invalid(format!(
                "device `{self}`: this idrag was built without the `{}` cargo feature (build with `cargo build --release --features {}`)",
                self.feature().unwrap_or_default(),
                self.feature().unwrap_or_default()
            )));
        }
        let d = backends::open(self)?;
        Ok(if autodiff { d.autodiff() } else { d })
    }
}

/// What one adapter is, as `idrag devices` lists it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Adapter {
    /// The `--device` name that selects it.
    pub device: String,
    pub name: String,
    /// `discrete GPU`, `integrated GPU`, `virtual GPU`, `CPU` (a software driver such
    /// as lavapipe) or `other`.
    pub kind: String,
    pub driver: String,
}

/// What this build offers and what it finds on this machine.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Survey {
    /// Every backend this build has, by its `--device` name.
    pub built: Vec<&'static str>,
    /// Backends of the toolkit this build lacks, with the feature that adds each.
    pub not_built: Vec<(&'static str, &'static str)>,
    /// GPU adapters found (wgpu builds only).
    pub adapters: Vec<Adapter>,
    /// Why a backend found nothing (for example no Vulkan driver).
    pub notes: Vec<String>,
}

/// Lists the backends and adapters.
pub fn survey() -> Survey {
    let all = [
        ("flex", DeviceSpec::Flex),
        ("ndarray", DeviceSpec::Ndarray),
        ("wgpu", DeviceSpec::Wgpu(None)),
        ("vulkan", DeviceSpec::Vulkan(None)),
        ("cuda", DeviceSpec::Cuda(0)),
    ];
    let built = all
        .iter()
        .filter(|(_, s)| s.built())
        .map(|&(n, _)| n)
        .collect();
    let not_built = all
        .iter()
        .filter(|(_, s)| !s.built())
        .map(|&(n, s)| (n, s.feature().unwrap_or_default()))
        .collect();
    let (adapters, notes) = backends::adapters();
    Survey {
        built,
        not_built,
        adapters,
        notes,
    }
}

#[cfg(feature = "wgpu")]
mod gpu {
    //! wgpu's adapters, counted as cubecl counts them: each device type from zero on
    //! its own (`DiscreteGpu(n)` is the n-th discrete adapter), the CPU kind unnumbered.

    use super::{Adapter, DeviceSpec};
    use crate::{AppError, Result};
    use burn::tensor::wgpu::{WgpuBackend, wgpu};
    use burn::tensor::{Device, DeviceKind};
    use std::collections::HashMap;
    use std::sync::Mutex;

    /// The graphics APIs wgpu's automatic choice tries, best first (cubecl's chain).
    fn auto_chain() -> Vec<wgpu::Backend> {
        if cfg!(target_os = "macos") {
            vec![wgpu::Backend::Metal]
        } else {
            vec![
                wgpu::Backend::Vulkan,
                wgpu::Backend::Dx12,
                wgpu::Backend::Gl,
            ]
        }
    }

    fn probe(api: wgpu::Backend) -> Vec<wgpu::AdapterInfo> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: api.into(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        pollster::block_on(instance.enumerate_adapters(api.into()))
            .iter()
            .map(wgpu::Adapter::get_info)
            .collect()
    }

    /// The API an automatic device comes up on and its adapters: the first with a
    /// GPU, else the first with a software adapter.
    pub fn settle(vulkan_only: bool) -> Option<(wgpu::Backend, Vec<wgpu::AdapterInfo>)> {
        let chain = if vulkan_only {
            vec![wgpu::Backend::Vulkan]
        } else {
            auto_chain()
        };
        let mut software = None;
        for api in chain {
            let found = probe(api);
            if found.iter().any(|a| a.device_type != wgpu::DeviceType::Cpu) {
                return Some((api, found));
            }
            if software.is_none() && !found.is_empty() {
                software = Some((api, found));
            }
        }
        software
    }

    fn kind_of(adapters: &[wgpu::AdapterInfo], n: usize) -> DeviceKind {
        let ty = adapters[n].device_type;
        let before = adapters[..n].iter().filter(|a| a.device_type == ty).count();
        match ty {
            wgpu::DeviceType::DiscreteGpu => DeviceKind::DiscreteGpu(before),
            wgpu::DeviceType::IntegratedGpu => DeviceKind::IntegratedGpu(before),
            wgpu::DeviceType::VirtualGpu => DeviceKind::VirtualGpu(before),
            wgpu::DeviceType::Cpu | wgpu::DeviceType::Other => DeviceKind::Cpu,
        }
    }

    fn kind_name(ty: wgpu::DeviceType) -> &'static str {
        match ty {
            wgpu::DeviceType::DiscreteGpu => "discrete GPU",
            wgpu::DeviceType::IntegratedGpu => "integrated GPU",
            wgpu::DeviceType::VirtualGpu => "virtual GPU",
            wgpu::DeviceType::Cpu => "CPU",
            wgpu::DeviceType::Other => "other",
        }
    }

    pub fn adapters(out: &mut Vec<Adapter>, notes: &mut Vec<String>) {
        for (label, vulkan_only) in [("wgpu", false), ("vulkan", true)] {
            if label == "vulkan" && !cfg!(feature = "vulkan") {
                continue;
            }
            match settle(vulkan_only) {
                Some((api, found)) => out.extend(found.iter().enumerate().map(|(i, a)| Adapter {
                    device: format!("{label}:{i}"),
                    name: a.name.clone(),
                    kind: format!("{} on {api:?}", kind_name(a.device_type)),
                    driver: format!("{} {}", a.driver, a.driver_info).trim().to_string(),
                })),
                None => notes.push(format!(
                    "{label}: no adapter found (on Linux, a Vulkan driver; on a machine without a GPU, lavapipe from mesa-vulkan-drivers)"
                )),
            }
        }
    }

    /// Devices brought up so far: burn brings each selector up once per process.
    static OPEN: Mutex<Option<HashMap<DeviceSpec, Device>>> = Mutex::new(None);

    pub fn open(spec: DeviceSpec) -> Result<Device> {
        let (index, vulkan) = match spec {
            DeviceSpec::Wgpu(i) => (i, false),
            DeviceSpec::Vulkan(i) => (i, true),
            _ => unreachable!("only wgpu devices come here"),
        };
        let mut open = idrag_files::lock(&OPEN);
        let open = open.get_or_insert_with(HashMap::new);
        if let Some(d) = open.get(&spec) {
            return Ok(d.clone());
        }
        let none = || {
            AppError::Invalid(format!(
                "device `{spec}`: no adapter found (on Linux, install a Vulkan driver; without a GPU, lavapipe from mesa-vulkan-drivers)"
            ))
        };
        let (_, found) = settle(vulkan).ok_or_else(none)?;
        let kind = match index {
            None => DeviceKind::DefaultDevice,
            Some(n) if n < found.len() => kind_of(&found, n),
            Some(n) => {
                return Err(AppError::Invalid(format!(
                    "device `{spec}`: this machine has {} (`idrag devices` lists them), no adapter {n}",
                    idrag_limits::count(found.len(), "adapter")
                )));
            }
        };
        let api = if vulkan {
            WgpuBackend::Vulkan
        } else {
            WgpuBackend::Auto
        };
        let device = Device::wgpu_options()
            .device_kind(kind)
            .graphics_api(api)
            .init()
            .map_err(|e| AppError::Invalid(format!("device `{spec}`: {e}")))?;
        open.insert(spec, device.clone());
        Ok(device)
    }
}

mod backends {
    use super::{Adapter, DeviceSpec};
    use crate::Result;
    use burn::tensor::Device;

    pub fn adapters() -> (Vec<Adapter>, Vec<String>) {
        #[allow(unused_mut)]
        let (mut adapters, mut notes) = (Vec::new(), Vec::new());
        #[cfg(feature = "wgpu")]
        super::gpu::adapters(&mut adapters, &mut notes);
        (adapters, notes)
    }

    /// Brings up a device of a backend this build has (checked by the caller).
    pub fn open(spec: DeviceSpec) -> Result<Device> {
        match spec {
            DeviceSpec::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            // burn-ndarray is deprecated in 0.22; kept for comparison
            DeviceSpec::Ndarray => Ok(Device::ndarray()),
            #[cfg(feature = "wgpu")]
            DeviceSpec::Wgpu(_) | DeviceSpec::Vulkan(_) => super::gpu::open(spec),
            // burn's CUDA device is lazy: a missing GPU shows at the first tensor.
            #[cfg(feature = "cuda")]
            DeviceSpec::Cuda(i) => Ok(Device::cuda(i)),
            #[allow(unreachable_patterns)]
            _ => unreachable!("DeviceSpec::device checks the build first"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_names_read_and_print_back() {
        for text in ["flex", "ndarray", "wgpu", "wgpu:1", "vulkan:0", "cuda:2"] {
            let spec: DeviceSpec = text.parse().unwrap();
            assert_eq!(spec.to_string(), text);
        }
        assert_eq!("cuda".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(0));
        for (bad, says) in [
            ("tpu", "is not one of"),
            ("wgpu:x", "not an adapter number"),
            ("flex:1", "takes no number"),
        ] {
            let e = bad.parse::<DeviceSpec>().unwrap_err().to_string();
            assert!(e.contains(says) && e.contains(bad), "{bad}: {e}");
        }
        assert_eq!(
            parse_devices("flex, wgpu:0").unwrap(),
            vec![DeviceSpec::Flex, DeviceSpec::Wgpu(Some(0))]
        );
    }

    #[test]
    fn a_backend_the_build_lacks_names_its_feature() {
        let s = survey();
        assert!(s.built.contains(&"flex"));
        for (name, feature) in &s.not_built {
            let spec: DeviceSpec = name.parse().unwrap();
            let e = spec.device(false).unwrap_err().to_string();
            assert!(e.contains(&format!("--features {feature}")), "{e}");
        }
    }
}
