//! Adapter choice and reporting: a real GPU when there is one, else Mesa's lavapipe (Vulkan) or llvmpipe
//! (GL). `WGPU_BACKEND` (e.g. `vulkan`, `gl`) restricts the backends and `WGPU_ADAPTER_NAME` picks an
//! adapter by a case-insensitive substring of its name.

use super::error::GpuError;

/// What the renderer runs on, as logged and recorded in job metadata (`job.json`, manifests). The
/// fields are in alphabetical order, the order in which those files have always listed them.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AdapterReport {
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub name: String,
}

impl AdapterReport {
    pub fn from_info(info: &wgpu::AdapterInfo) -> AdapterReport {
        AdapterReport {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend).to_lowercase(),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        }
    }

    /// Whether this is a software rasteriser (lavapipe, llvmpipe, SwiftShader, ...).
    pub fn is_software(&self) -> bool {
        self.device_type == "Cpu"
    }
}

impl std::fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {}", self.name, self.backend, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, ", {} {}", self.driver, self.driver_info)?;
        }
        write!(f, ")")
    }
}

/// Preference order: discrete > integrated > virtual > other > software; Vulkan before GL at equal kind.
fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Metal | wgpu::Backend::Dx12 => 1,
        _ => 2,
    };
    (kind, backend)
}

/// The backends to try: `WGPU_BACKEND` if set, else Vulkan and GL.
pub fn backends_from_env() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::GL)
}

/// Picks an adapter (see the module doc). Vulkan is tried on its own first and GL only when Vulkan has
/// no (matching) adapter: initialising GL (EGL) probes display servers and logs about them on headless
/// machines. The instance is returned with the adapter, which must not outlive it.
pub fn choose_adapter(
    backends: wgpu::Backends,
) -> Result<(wgpu::Instance, wgpu::Adapter), GpuError> {
    let wanted = std::env::var("WGPU_ADAPTER_NAME").ok();
    let mut available = Vec::new();
    for group in [
        backends & wgpu::Backends::VULKAN,
        backends - wgpu::Backends::VULKAN,
    ] {
        if group.is_empty() {
            continue;
        }
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = group;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(group));
        adapters.sort_by_key(|a| rank(&a.get_info()));
        available.extend(
            adapters
                .iter()
                .map(|a| AdapterReport::from_info(&a.get_info()).to_string()),
        );
        let chosen = match &wanted {
            Some(w) => {
                let w = w.to_lowercase();
                adapters
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&w))
            }
            None => adapters.into_iter().next(),
        };
        if let Some(a) = chosen {
            return Ok((instance, a));
        }
    }
    match wanted {
        Some(wanted) if !available.is_empty() => Err(GpuError::NoMatchingAdapter {
            wanted,
            available: available.join("; "),
        }),
        _ => Err(GpuError::NoAdapter {
            backends: backend_names(backends),
        }),
    }
}

/// `vulkan, gl` for a set of backends.
fn backend_names(backends: wgpu::Backends) -> String {
    let names = [
        (wgpu::Backends::VULKAN, "vulkan"),
        (wgpu::Backends::GL, "gl"),
        (wgpu::Backends::METAL, "metal"),
        (wgpu::Backends::DX12, "dx12"),
    ];
    let v: Vec<&str> = names
        .iter()
        .filter(|(b, _)| backends.contains(*b))
        .map(|(_, n)| *n)
        .collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}
