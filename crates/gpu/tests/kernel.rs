//! The kernel template compiles with every feature on, generated pattern functions included.
use candela_gpu::pack::{Features, Packed};
use candela_gpu::shader::{generate, KernelOpts};

/// A `pat_call` module as pack.rs builds it, for two expressions of a cal library.
fn pattern_module() -> String {
    let mut lib = candela_cal::CalLibrary::new();
    let a = lib.compile("if(sin(Px*3)-.2, arg(1), Dz*.5)", None).expect("compile");
    let b = lib.compile("select(floor(Py)+1, 0.2, 0.9, 0.4)", None).expect("compile");
    let code = candela_cal::wgsl::generate(&lib, &[("patf0", &a), ("patf1", &b)]).expect("generate");
    let mut s = code.source;
    s.push_str("fn pat_call(fi: u32, env: ptr<function, CalEnv>) -> f32 {\n    switch fi {\n        case 0u: { return patf0(env); }\n        case 1u: { return patf1(env); }\n        default: { return 0.0; }\n    }\n}\n");
    s
}

#[test]
fn compiles_with_all_features() {
    let ctx = match candela_gpu::GpuContext::open(candela_gpu::AdapterPolicy::AllowSoftware) {
        Ok(c) => c,
        Err(e) => { eprintln!("skipped: {e}"); return; }
    };
    let mut pk = Packed::default();
    pk.feat = Features { poly: true, sphere: true, cone: true, ring: true, mesh: true, inst: true, normal: true,
        glass: true, dielectric: true, calpat: true };
    pk.calpat = pattern_module();
    let src = generate(&pk, &KernelOpts { bench: true, ..KernelOpts::default() });
    assert!(src.contains("fn pat_call(") && src.contains("fn pat_env("), "pattern functions missing from the kernel");
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let _m = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("all"), source: wgpu::ShaderSource::Wgsl(src.into()) });
    if let Some(e) = pollster::block_on(scope.pop()) { panic!("{e}"); }
}
