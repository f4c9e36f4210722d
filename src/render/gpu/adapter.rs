//! Adapter choice and reporting: a real GPU when there is one, else Mesa's lavapipe (Vulkan) or llvmpipe
//! (GL). `WGPU_BACKEND` (e.g. `vulkan`, `gl`) restricts the backends and `WGPU_ADAPTER_NAME` picks an
//! adapter by a case-insensitive substring of its name. On a machine without a Wayland session, Mesa's
//! device-selection layer is kept from probing for one ([`quiet_headless_device_select`]).

use super::error::GpuError;
use std::ffi::OsString;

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

/// Variables with which the user asks Mesa's device-selection layer for something: it is left on then.
const DEVICE_SELECT_REQUESTS: [&str; 4] = [
    "NODEVICE_SELECT",
    "MESA_VK_DEVICE_SELECT",
    "MESA_VK_DEVICE_SELECT_FORCE_DEFAULT_DEVICE",
    "DRI_PRIME",
];

/// Turns Mesa's Vulkan device-selection layer off (`NODEVICE_SELECT=1`) where its Wayland probe can only
/// fail, so that it does not print `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
/// on every run of a headless machine.
///
/// That line does not come from wgpu: `VK_LAYER_MESA_device_select`, the implicit layer that
/// `mesa-vulkan-drivers` installs, asks the Wayland compositor which GPU drives the display from inside
/// `vkEnumeratePhysicalDevices` whenever the instance enabled `VK_KHR_wayland_surface` (wgpu 30 always
/// enables it when the driver offers it), and libwayland's `wl_display_connect` prints the line (twice
/// per enumeration) when it has no socket to try. The GL backend does not print it: with no display
/// handle wgpu opens EGL's surfaceless platform.
///
/// The layer is turned off only when that probe cannot succeed (no `WAYLAND_SOCKET`, no absolute
/// `WAYLAND_DISPLAY`, and `XDG_RUNTIME_DIR` unset or relative: exactly the case in which libwayland
/// prints the line) and when the user set none of [`DEVICE_SELECT_REQUESTS`]. The layer only reorders
/// the devices Vulkan reports ([`choose_adapter`] ranks them itself); it hides no device and no error,
/// and every real failure (no driver, no adapter, a wrong `WGPU_BACKEND` or `WGPU_ADAPTER_NAME`) is
/// reported as before. It changes this process's environment, so it runs at most once: `main` calls
/// it before any thread starts, and [`choose_adapter`] calls it for library users (the Vulkan loader
/// reads the variable when an instance is created).
pub fn quiet_headless_device_select() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if cfg!(unix) && wayland_probe_fails_loudly(|k| std::env::var_os(k)) {
            tracing::debug!(
                "no Wayland session: NODEVICE_SELECT=1 keeps Mesa's device-select layer from probing one"
            );
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    });
}

/// Whether libwayland's `wl_display_connect(NULL)` would fail without trying a socket (and print
/// `XDG_RUNTIME_DIR is invalid or not set`) with the environment `var`, and no variable of
/// [`DEVICE_SELECT_REQUESTS`] is set.
fn wayland_probe_fails_loudly(var: impl Fn(&str) -> Option<OsString>) -> bool {
    let absolute = |k: &str| var(k).is_some_and(|v| v.to_string_lossy().starts_with('/'));
    var("WAYLAND_SOCKET").is_none()
        && !absolute("WAYLAND_DISPLAY")
        && !absolute("XDG_RUNTIME_DIR")
        && DEVICE_SELECT_REQUESTS.iter().all(|k| var(k).is_none())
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
        if group.contains(wgpu::Backends::VULKAN) {
            quiet_headless_device_select();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<OsString> + 'a {
        move |k| {
            vars.iter()
                .find(|(name, _)| *name == k)
                .map(|(_, v)| OsString::from(v))
        }
    }

    #[test]
    fn the_device_select_layer_is_quieted_only_where_its_wayland_probe_must_fail() {
        // A headless shell (a container, a CI job, `sudo -i`): nothing to connect to.
        assert!(wayland_probe_fails_loudly(env(&[])));
        assert!(wayland_probe_fails_loudly(env(&[(
            "WAYLAND_DISPLAY",
            "wayland-0"
        )])));
        assert!(wayland_probe_fails_loudly(env(&[(
            "XDG_RUNTIME_DIR",
            "run/user/0"
        )])));
        // A desktop or logind session: libwayland can try a socket, and prints nothing if none is there.
        assert!(!wayland_probe_fails_loudly(env(&[(
            "XDG_RUNTIME_DIR",
            "/run/user/1000"
        )])));
        assert!(!wayland_probe_fails_loudly(env(&[(
            "WAYLAND_DISPLAY",
            "/tmp/wl-0"
        )])));
        assert!(!wayland_probe_fails_loudly(env(&[("WAYLAND_SOCKET", "5")])));
        // The user asked the layer for something.
        for k in DEVICE_SELECT_REQUESTS {
            assert!(!wayland_probe_fails_loudly(env(&[(k, "1")])), "{k}");
        }
    }
}
