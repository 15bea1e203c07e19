//! Adapter and device selection.
//!
//! Rules (for the `-g` option): `-g+` requires a GPU and accepts a software
//! Vulkan adapter (lavapipe), `-g-` means CPU, the default uses a hardware GPU
//! if one is present. [`AdapterPolicy`] expresses the first and last cases.
//! `CANDELA_GPU_ADAPTER=<substring>` picks an adapter by name.

use crate::GpuError;

/// Which adapters may be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPolicy {
    /// Hardware GPUs only (the default backend choice).
    HardwareOnly,
    /// Any adapter, software (lavapipe, `DeviceType::Cpu`) included (`-g+`).
    AllowSoftware,
}

/// An opened device.
pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
}

fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// True for software adapters (lavapipe, SwiftShader, llvmpipe).
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let n = info.name.to_lowercase();
    info.device_type == wgpu::DeviceType::Cpu || n.contains("llvmpipe") || n.contains("lavapipe") || n.contains("swiftshader")
}

impl GpuContext {
    /// Open the best adapter allowed by `policy`.
    pub fn open(policy: AdapterPolicy) -> Result<GpuContext, GpuError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter(
                "no Vulkan adapter found (is a Vulkan loader and driver installed? try VK_DRIVER_FILES=<icd.json>)".into(),
            ));
        }
        let want = std::env::var("CANDELA_GPU_ADAPTER").ok().map(|s| s.to_lowercase());
        let mut cands: Vec<(wgpu::Adapter, wgpu::AdapterInfo)> = adapters.into_iter().map(|a| { let i = a.get_info(); (a, i) }).collect();
        let names: Vec<String> = cands.iter().map(|(_, i)| format!("{} ({:?})", i.name, i.device_type)).collect();
        if let Some(w) = &want {
            cands.retain(|(_, i)| i.name.to_lowercase().contains(w.as_str()));
            if cands.is_empty() {
                return Err(GpuError::NoAdapter(format!("CANDELA_GPU_ADAPTER={w} matches none of: {}", names.join(", "))));
            }
        }
        if policy == AdapterPolicy::HardwareOnly {
            cands.retain(|(_, i)| !is_software(i));
            if cands.is_empty() {
                return Err(GpuError::NoAdapter(format!("only software adapters found: {} (use -g+ to allow them)", names.join(", "))));
            }
        }
        cands.sort_by_key(|(_, i)| (type_rank(i.device_type), is_software(i)));
        let (adapter, info) = cands.into_iter().next().expect("non-empty");
        let limits = adapter.limits();
        // timestamps for the traversal benchmark (GpuIntersector::bench), where available
        let features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let dd = wgpu::DeviceDescriptor {
            label: Some("candela"),
            required_features: features,
            required_limits: limits,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&dd))
            .map_err(|e| GpuError::Device(format!("{}: {e}", info.name)))?;
        Ok(GpuContext { instance, adapter, device, queue, info })
    }

    /// "name (type, backend, driver)".
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!("{} ({:?}, {:?}, {} {})", i.name, i.device_type, i.backend, i.driver, i.driver_info)
    }
}
