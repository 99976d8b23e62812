//! Opening a [`DeviceChoice`]: the Burn device and, for wgpu, the adapter it runs on.

use std::sync::{Mutex, MutexGuard};

use burn::tensor::wgpu::WgpuBackend;
use burn::tensor::{Device, DeviceKind};

use crate::adapter::list_adapters_locked;
use crate::{AdapterInfo, AdapterKind, DeviceChoice, DeviceError, GraphicsApi, WgpuSelector};

/// A device ready for tensors, and what it is.
#[derive(Clone, Debug)]
pub struct OpenDevice {
    /// What was asked for.
    pub choice: DeviceChoice,
    /// The Burn device (add `.autodiff()` to train on it).
    pub device: Device,
    /// The wgpu adapter behind it; `None` on the CPU backends.
    pub adapter: Option<AdapterInfo>,
}

impl OpenDevice {
    /// One line for a log: the backend and, for wgpu, the adapter's name, API and kind.
    pub fn describe(&self) -> String {
        match (&self.choice, &self.adapter) {
            (_, Some(adapter)) => format!("{} → wgpu adapter {adapter}", self.choice),
            (DeviceChoice::NdArray, None) => "ndarray (CPU)".to_string(),
            (choice, None) => format!("{choice} (CPU)"),
        }
    }

    /// A warning worth printing before long work, if any: a software rasterizer.
    pub fn warning(&self) -> Option<String> {
        let adapter = self.adapter.as_ref().filter(|a| a.is_software())?;
        Some(format!(
            "wgpu adapter '{}' is a software rasterizer: it runs on the CPU, far slower than \
             --device flex; install the GPU's driver (e.g. its Vulkan ICD) or pick another \
             adapter (`ponnet devices`, --device wgpu:N)",
            adapter.name
        ))
    }
}

/// Devices opened so far: a wgpu runtime can be set up once per process, so a second
/// `open` of the same choice returns the first result (errors included).
static OPENED: Mutex<Vec<(DeviceChoice, Result<OpenDevice, DeviceError>)>> = Mutex::new(Vec::new());

/// Serialises every wgpu instance this crate creates (listing and opening).
static WGPU: Mutex<()> = Mutex::new(());

pub(crate) fn wgpu_lock() -> MutexGuard<'static, ()> {
    WGPU.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Opens `choice`: CPU backends at once; wgpu by starting its runtime on the selected
/// adapter and reading back which adapter that is. Never panics: no adapter, an index
/// past the list or a runtime that refuses are [`DeviceError`]s.
pub fn open(choice: &DeviceChoice) -> Result<OpenDevice, DeviceError> {
    let selector = match choice {
        DeviceChoice::Flex => return Ok(cpu(choice, Device::flex())),
        #[allow(deprecated)] // NdArray is deprecated in Burn 0.22; kept as a CPU reference.
        DeviceChoice::NdArray => return Ok(cpu(choice, Device::ndarray())),
        DeviceChoice::Wgpu(selector) => selector,
    };
    let mut opened = OPENED.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, result)) = opened.iter().find(|(c, _)| c == choice) {
        return result.clone();
    }
    let result = {
        let _wgpu = wgpu_lock();
        open_wgpu(choice, selector)
    };
    opened.push((choice.clone(), result.clone()));
    result
}

fn cpu(choice: &DeviceChoice, device: Device) -> OpenDevice {
    OpenDevice {
        choice: choice.clone(),
        device,
        adapter: None,
    }
}

fn open_wgpu(choice: &DeviceChoice, selector: &WgpuSelector) -> Result<OpenDevice, DeviceError> {
    let (api, kind, expected) = match selector {
        WgpuSelector::Auto => (WgpuBackend::Auto, DeviceKind::DefaultDevice, None),
        WgpuSelector::Api(api) => (backend(*api), DeviceKind::DefaultDevice, None),
        WgpuSelector::Index(index) => {
            let (api, kind, adapter) = by_index(*index)?;
            (backend(api), kind, Some(adapter))
        }
    };
    let failed = |message: String| DeviceError::Wgpu {
        choice: choice.to_string(),
        message,
    };
    let mut options = burn::tensor::Device::wgpu_options().device_kind(kind);
    if api != WgpuBackend::Auto {
        options = options.graphics_api(api);
    }
    let (device, setup) = options
        .init_with_setup()
        .map_err(|e| failed(e.to_string()))?;
    let info = setup.adapter.get_info();
    let adapter = AdapterInfo::from_wgpu(&info)
        .ok_or_else(|| failed(format!("adapter '{}' is on {:?}", info.name, info.backend)))?;
    if let Some(want) = expected.filter(|want| want.name != adapter.name || want.api != adapter.api)
    {
        return Err(failed(format!(
            "asked for adapter {want}, the runtime opened {adapter}"
        )));
    }
    Ok(OpenDevice {
        choice: choice.clone(),
        device,
        adapter: Some(adapter),
    })
}

fn backend(api: GraphicsApi) -> WgpuBackend {
    match api {
        GraphicsApi::Vulkan => WgpuBackend::Vulkan,
        GraphicsApi::Metal => WgpuBackend::Metal,
        GraphicsApi::Dx12 => WgpuBackend::Dx12,
        GraphicsApi::Gl => WgpuBackend::Gl,
    }
}

/// Adapter `index` of the list as Burn's selector for it: its API and its kind's own
/// index there (Burn counts adapters per kind and API).
fn by_index(index: usize) -> Result<(GraphicsApi, DeviceKind, AdapterInfo), DeviceError> {
    let all = list_adapters_locked();
    let Some(adapter) = all.get(index).cloned() else {
        let found = match all.len() {
            0 => "this machine has no wgpu adapter".to_string(),
            n => format!("this machine has {n} (0..={})", n - 1),
        };
        return Err(DeviceError::NoSuchAdapter { index, found });
    };
    let rank = all[..index]
        .iter()
        .filter(|a| a.api == adapter.api && a.kind == adapter.kind)
        .count();
    let not_selectable = |why: &str| DeviceError::NotSelectable {
        index,
        name: adapter.name.clone(),
        why: why.to_string(),
    };
    let kind = match adapter.kind {
        AdapterKind::DiscreteGpu => DeviceKind::DiscreteGpu(rank),
        AdapterKind::IntegratedGpu => DeviceKind::IntegratedGpu(rank),
        AdapterKind::VirtualGpu => DeviceKind::VirtualGpu(rank),
        AdapterKind::Cpu if rank == 0 => DeviceKind::Cpu,
        AdapterKind::Cpu => {
            return Err(not_selectable(
                "Burn selects only the first software adapter of a graphics API",
            ));
        }
        AdapterKind::Other => {
            return Err(not_selectable(
                "Burn 0.22 has no selector for adapters of kind 'other'; use --device wgpu \
                 with CUBECL_WGPU_DEFAULT_DEVICE=Other(N)",
            ));
        }
    };
    Ok((adapter.api, kind, adapter))
}
