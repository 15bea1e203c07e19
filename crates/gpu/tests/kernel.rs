//! The kernel template compiles with every feature on, generated pattern functions included.
use candela_gpu::pack::{Features, Packed};
use candela_gpu::shader::{generate, KernelOpts};

/// A pattern module as pack.rs builds it (generated functions, `pat_args`,
/// `pat_value` with a brightfunc and a colorfunc set).
fn pattern_module() -> String {
    let mut lib = candela_cal::CalLibrary::new();
    let a = lib.compile("if(sin(Px*3)-.2, arg(1), Dz*.5)", None).expect("compile");
    let b = lib.compile("select(floor(Py)+1, 0.2, 0.9, 0.4)", None).expect("compile");
    let code = candela_cal::wgsl::generate(&lib, &[("patf0", &a), ("patf1", &b)]).expect("generate");
    let mut s = code.source;
    s.push_str("fn pat_args(env: ptr<function, CalEnv>, base: u32, na: u32) {\n    (*env).nargs = na;\n    if (na > 0u) { (*env).arg[0] = bitcast<f32>(D[OFF_PARG + base]); }\n}\n");
    s.push_str("fn pat_value(ps: u32, env: ptr<function, CalEnv>) -> vec3f {\n    switch ps {\n        case 0u: { return vec3f(patf0(env)); }\n        case 1u: { return vec3f(patf0(env), patf1(env), patf1(env)); }\n        case 1000u: { return vec3f(dat_interp0(patf0(env), patf1(env), 0.5)); }\n        default: { return vec3f(1.0); }\n    }\n}\n");
    // a 3-D data array as pack.rs uploads it (values at OFF_PARG + 0)
    let d = candela_cal::data::DataArray::parse("3\n0 1 2\n0 2 3\n-1 1 2\n1 2 3 4 5 6 7 8 9 10 11 12").expect("data");
    s.push_str(&candela_gpu::pack::data_wgsl(0, &d, 0));
    s.push_str("fn tex_value(ts: u32, env: ptr<function, CalEnv>) -> vec4f { return vec4f(patf0(env), 0.0, patf1(env), 1.0); }\n");
    // the call sites' own switches (pack.rs `pat_value_fn`, `tex_value_fn` with the sets they reach)
    for site in ["src", "shadow"] {
        s.push_str(&format!("fn pat_value_{site}(ps: u32, env: ptr<function, CalEnv>) -> vec3f {{\n    switch ps {{\n        case 0u: {{ return vec3f(patf0(env)); }}\n        default: {{ set_fail(FAIL_PATCTX); return vec3f(1.0); }}\n    }}\n}}\n"));
        s.push_str(&format!("fn tex_value_{site}(ts: u32, env: ptr<function, CalEnv>) -> vec4f {{ return vec4f(patf1(env), 0.0, 0.0, 1.0); }}\n"));
    }
    s.push_str("fn mix_value(ms: u32, env: ptr<function, CalEnv>) -> vec2f { return vec2f(patf0(env), 1.0); }\n");
    s.push_str("fn brdf_value(bs: u32, env: ptr<function, CalEnv>, l0: f32, l1: f32, l2: f32, om: f32) -> vec2f { return vec2f(patf0(env) * l0 + l1 * l2 * om, 1.0); }\n");
    s.push_str("fn orient_value(os: u32, env: ptr<function, CalEnv>) -> vec4f {\n    switch os {\n        case 0u: { return vec4f(patf0(env), patf1(env), 0.0, 1.0); }\n        default: { return vec4f(0.0); }\n    }\n}\n");
    s
}

#[test]
fn compiles_with_all_features() {
    let ctx = match candela_gpu::GpuContext::open(candela_gpu::AdapterPolicy::AllowSoftware) {
        Ok(c) => c,
        Err(e) => { eprintln!("skipped: {e}"); return; }
    };
    // with and without the chain loop (patterns.wgsl `pat_chain`; one pattern per material)
    for chain in [true, false] {
        let mut pk = Packed::default();
        pk.feat = Features { poly: true, sphere: true, cone: true, ring: true, mesh: true, inst: true, normal: true,
            glass: true, dielectric: true, calpat: true, calpat_shadow: true, calpat_src: true, ashik: true, aniso: true, mix: true, tex: true,
            brdf: true, text: true, chain, ptext: true, amat: true, mirror: true, virt: true };
        pk.calpat = pattern_module();
        let src = generate(&pk, &KernelOpts { bench: true, ..KernelOpts::default() });
        assert!(src.contains("fn pat_value(") && src.contains("fn ray_env("), "pattern functions missing from the kernel");
        for f in ["fn m_ashik(", "fn m_aniso(", "fn orient_frame(", "fn agausst_step(", "fn raymixture(", "fn dat_interp", "fn texture(", "fn text_pattern(", "fn ptext_glyph(", "fn m_brdf2(", "fn dirbrdf(", "fn raymixtext(", "fn inglyph(", "fn m_clip(", "fn m_mirror(", "fn virtual_chain("] { assert!(src.contains(f), "{f} missing from the kernel"); }
        assert_eq!(src.contains("fn pat_chain("), chain);
        for f in ["fn raytexture_src(", "fn raytexture_shadow(", "fn pattern_src(", "fn texture_shadow(", "pat_value_shadow(D[", "tex_value_src(D["] {
            assert!(src.contains(f), "{f} missing from the kernel (shader.rs pattern_variant)");
        }
        assert_eq!(src.contains("fn pat_chain_src("), chain);
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let _m = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("all"), source: wgpu::ShaderSource::Wgsl(src.into()) });
        if let Some(e) = pollster::block_on(scope.pop()) { panic!("chain {chain}: {e}"); }
    }
}
