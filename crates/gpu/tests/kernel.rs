//! The kernel template compiles with every feature on.
use candela_gpu::pack::{Features, Packed};
use candela_gpu::shader::{generate, KernelOpts};

#[test]
fn compiles_with_all_features() {
    let ctx = match candela_gpu::GpuContext::open(candela_gpu::AdapterPolicy::AllowSoftware) {
        Ok(c) => c,
        Err(e) => { eprintln!("skipped: {e}"); return; }
    };
    let mut pk = Packed::default();
    pk.feat = Features { poly: true, sphere: true, cone: true, ring: true, mesh: true, inst: true, normal: true,
        glass: true, dielectric: true, skybr: true, perez: true };
    let src = generate(&pk, &KernelOpts { bench: true, ..KernelOpts::default() });
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let _m = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("all"), source: wgpu::ShaderSource::Wgsl(src.into()) });
    if let Some(e) = pollster::block_on(scope.pop()) { panic!("{e}"); }
}
