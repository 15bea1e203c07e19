//! Adapter and device selection.
//!
//! Rules (for the `-g` option): `-g+` requires a GPU and accepts a software
//! Vulkan adapter (lavapipe), `-g-` means CPU, the default uses a hardware GPU
//! if one is present. [`AdapterPolicy`] expresses the first and last cases.
//! `CANDELA_GPU_ADAPTER=<substring>` picks an adapter by name.
//! [`GpuContext::open_all`] opens every suitable adapter (several GPUs), with
//! `CANDELA_GPU_LOGICAL=<n>` (n logical devices per adapter, for tests) and
//! `CANDELA_GPUS=<n>` (at most n devices).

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
    /// Which logical device on its adapter (0 for the first; see [`GpuContext::open_logical`]).
    pub ordinal: usize,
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

/// Vulkan adapters allowed by `policy` and `CANDELA_GPU_ADAPTER`, best first
/// (discrete > integrated > virtual > other > CPU, hardware before software).
fn candidates(policy: AdapterPolicy) -> Result<(wgpu::Instance, Vec<(wgpu::Adapter, wgpu::AdapterInfo)>), GpuError> {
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
    // stable: adapters of one rank keep the driver's order (device 0, 1, ...)
    cands.sort_by_key(|(_, i)| (type_rank(i.device_type), is_software(i)));
    Ok((instance, cands))
}

/// A positive integer from the environment.
fn env_count(name: &str) -> Option<usize> {
    std::env::var(name).ok().and_then(|v| v.trim().parse::<usize>().ok()).filter(|&n| n > 0)
}

impl GpuContext {
    /// Open the best adapter allowed by `policy`.
    pub fn open(policy: AdapterPolicy) -> Result<GpuContext, GpuError> {
        let (instance, cands) = candidates(policy)?;
        let (adapter, info) = cands.into_iter().next().expect("non-empty");
        Self::open_adapter(instance, adapter, info, 0)
    }

    /// Open a device on `adapter` (`ordinal`: which logical copy on it, 0 for the first).
    pub fn open_adapter(instance: wgpu::Instance, adapter: wgpu::Adapter, info: wgpu::AdapterInfo, ordinal: usize) -> Result<GpuContext, GpuError> {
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
        Ok(GpuContext { instance, adapter, device, queue, info, ordinal })
    }

    /// Every suitable adapter, one device each, best first (for [`crate::MultiBackend`]).
    ///
    /// * Software adapters are left out when a hardware GPU is present (a
    ///   lavapipe device would only slow a set of GPUs down), so with
    ///   [`AdapterPolicy::AllowSoftware`] they are used only on a machine without one.
    /// * The same physical GPU listed twice (same non-empty PCI bus id, e.g. by
    ///   two drivers) is opened once.
    /// * `CANDELA_GPU_LOGICAL=<n>` opens n logical devices on each adapter (for
    ///   testing the multi-device path on one GPU or on lavapipe), in the order
    ///   adapter 0, 1, ..., then the second copy of each.
    /// * `CANDELA_GPUS=<n>` keeps the first n.
    ///
    /// A device that fails to open is skipped (with a line on stderr) if another one opens.
    pub fn open_all(policy: AdapterPolicy) -> Result<Vec<GpuContext>, GpuError> {
        let (instance, mut cands) = candidates(policy)?;
        if cands.iter().any(|(_, i)| !is_software(i)) {
            cands.retain(|(_, i)| !is_software(i));
        }
        let mut seen = std::collections::HashSet::new();
        cands.retain(|(_, i)| i.device_pci_bus_id.is_empty() || seen.insert(i.device_pci_bus_id.clone()));
        let logical = env_count("CANDELA_GPU_LOGICAL").unwrap_or(1);
        let limit = env_count("CANDELA_GPUS").unwrap_or(usize::MAX);
        let mut plan = Vec::new();
        'outer: for k in 0..logical {
            for (a, i) in &cands {
                if plan.len() >= limit { break 'outer; }
                plan.push((a.clone(), i.clone(), k));
            }
        }
        Self::open_plan(instance, plan)
    }

    /// `n` logical devices on the best adapter allowed by `policy` (testing the
    /// multi-device path without several GPUs; environment variables other
    /// than `CANDELA_GPU_ADAPTER` are not read).
    pub fn open_logical(policy: AdapterPolicy, n: usize) -> Result<Vec<GpuContext>, GpuError> {
        let (instance, cands) = candidates(policy)?;
        let (a, i) = cands.into_iter().next().expect("non-empty");
        Self::open_plan(instance, (0..n.max(1)).map(|k| (a.clone(), i.clone(), k)).collect())
    }

    fn open_plan(instance: wgpu::Instance, plan: Vec<(wgpu::Adapter, wgpu::AdapterInfo, usize)>) -> Result<Vec<GpuContext>, GpuError> {
        let mut out = Vec::new();
        let mut errs = Vec::new();
        for (a, i, k) in plan {
            match Self::open_adapter(instance.clone(), a, i, k) {
                Ok(c) => out.push(c),
                Err(e) => errs.push(e),
            }
        }
        if out.is_empty() {
            return Err(errs.into_iter().next().unwrap_or_else(|| GpuError::NoAdapter("no adapter to open".into())));
        }
        for e in errs { eprintln!("candela: a GPU was not used: {e}"); }
        Ok(out)
    }

    /// "name (type, backend, driver)", with "#k" for a second or later logical device on one adapter.
    pub fn label(&self) -> String {
        if self.ordinal == 0 { self.describe() } else { format!("{} #{}", self.describe(), self.ordinal) }
    }

    /// "name (type, backend, driver)".
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!("{} ({:?}, {:?}, {} {})", i.name, i.device_type, i.backend, i.driver, i.driver_info)
    }
}
