//! What a wgpu adapter is, in words a user can act on.

use std::fmt;

use burn::tensor::wgpu::wgpu;

use crate::GraphicsApi;

/// The kind of hardware behind an adapter, as the graphics API reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AdapterKind {
    /// A GPU of its own.
    DiscreteGpu,
    /// A GPU sharing the CPU's memory.
    IntegratedGpu,
    /// A GPU of a virtual machine.
    VirtualGpu,
    /// Rendering on the CPU (llvmpipe, lavapipe, SwiftShader, WARP).
    Cpu,
    /// Whatever the API does not classify (OpenGL often says this of real GPUs).
    Other,
}

impl fmt::Display for AdapterKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::DiscreteGpu => "discrete GPU",
            Self::IntegratedGpu => "integrated GPU",
            Self::VirtualGpu => "virtual GPU",
            Self::Cpu => "CPU",
            Self::Other => "other",
        })
    }
}

/// One wgpu adapter: its name, graphics API, kind and driver.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterInfo {
    /// The adapter's name, e.g. `NVIDIA H100` or `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub name: String,
    /// The graphics API it is reached through.
    pub api: GraphicsApi,
    /// The hardware kind the API reports.
    pub kind: AdapterKind,
    /// Driver name and version, where the API gives them (may be empty).
    pub driver: String,
}

/// Names (lower case) of the software rasterizers a GPU-less machine falls back to.
const SOFTWARE_RASTERIZERS: [&str; 5] = [
    "llvmpipe",
    "lavapipe",
    "softpipe",
    "swiftshader",
    "microsoft basic render driver", // WARP
];

impl AdapterInfo {
    pub(crate) fn from_wgpu(info: &wgpu::AdapterInfo) -> Option<Self> {
        let api = match info.backend {
            wgpu::Backend::Vulkan => GraphicsApi::Vulkan,
            wgpu::Backend::Metal => GraphicsApi::Metal,
            wgpu::Backend::Dx12 => GraphicsApi::Dx12,
            wgpu::Backend::Gl => GraphicsApi::Gl,
            _ => return None,
        };
        let kind = match info.device_type {
            wgpu::DeviceType::DiscreteGpu => AdapterKind::DiscreteGpu,
            wgpu::DeviceType::IntegratedGpu => AdapterKind::IntegratedGpu,
            wgpu::DeviceType::VirtualGpu => AdapterKind::VirtualGpu,
            wgpu::DeviceType::Cpu => AdapterKind::Cpu,
            wgpu::DeviceType::Other => AdapterKind::Other,
        };
        let driver = [info.driver.trim(), info.driver_info.trim()]
            .into_iter()
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        Some(Self {
            name: info.name.trim().to_string(),
            api,
            kind,
            driver,
        })
    }

    /// Whether the adapter renders on the CPU: it works, but far slower than `flex`.
    pub fn is_software(&self) -> bool {
        let text = format!("{} {}", self.name, self.driver).to_ascii_lowercase();
        self.kind == AdapterKind::Cpu || SOFTWARE_RASTERIZERS.iter().any(|s| text.contains(s))
    }
}

impl fmt::Display for AdapterInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "'{}' on {}, {}", self.name, self.api, self.kind)?;
        if self.is_software() {
            f.write_str(" (software rasterizer)")?;
        }
        if !self.driver.is_empty() {
            write!(f, ", driver {}", self.driver)?;
        }
        Ok(())
    }
}

/// Every wgpu adapter on this machine, API by API (Vulkan, Metal, DX12, OpenGL): the list
/// that `ponnet devices` prints and `--device wgpu:N` indexes.
pub fn list_adapters() -> Vec<AdapterInfo> {
    let _wgpu = crate::open::wgpu_lock();
    list_adapters_locked()
}

/// [`list_adapters`] for a caller that holds the wgpu lock (instances must not come and go
/// on two threads at once: the Vulkan loader crashes).
pub(crate) fn list_adapters_locked() -> Vec<AdapterInfo> {
    let enabled = wgpu::Instance::enabled_backend_features();
    let mut adapters = Vec::new();
    for backend in [
        wgpu::Backend::Vulkan,
        wgpu::Backend::Metal,
        wgpu::Backend::Dx12,
        wgpu::Backend::Gl,
    ] {
        if !enabled.contains(backend.into()) {
            continue;
        }
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: backend.into(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let found = futures_lite::future::block_on(instance.enumerate_adapters(backend.into()));
        adapters.extend(
            found
                .iter()
                .filter_map(|a| AdapterInfo::from_wgpu(&a.get_info())),
        );
    }
    adapters
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(name: &str, kind: AdapterKind) -> AdapterInfo {
        AdapterInfo {
            name: name.into(),
            api: GraphicsApi::Gl,
            kind,
            driver: String::new(),
        }
    }

    #[test]
    fn software_rasterizers_are_recognised_by_kind_or_name() {
        assert!(adapter("llvmpipe (LLVM 15.0.6, 256 bits)", AdapterKind::Other).is_software());
        assert!(adapter("anything", AdapterKind::Cpu).is_software());
        assert!(adapter("Microsoft Basic Render Driver", AdapterKind::IntegratedGpu).is_software());
        assert!(!adapter("NVIDIA H100 80GB HBM3", AdapterKind::DiscreteGpu).is_software());
        let text = adapter("llvmpipe", AdapterKind::Cpu).to_string();
        assert_eq!(text, "'llvmpipe' on OpenGL, CPU (software rasterizer)");
    }
}
