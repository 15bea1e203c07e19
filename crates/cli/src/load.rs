//! Scene loading shared by rtrace and rpict: files -> scene -> flat world -> renderer.

use candela_geom::World;
use candela_render::{RenderParams, Renderer};
use candela_scene::RayPath;

/// Load the scene words (one octree, or .rad files) and set up the CPU renderer.
pub fn renderer(prog: &str, scene: &[String], params: RenderParams) -> Result<Renderer, String> {
    if scene.is_empty() {
        return Err(format!("{prog}: fatal - missing octree argument"));
    }
    let raypath = RayPath::from_env();
    let s = candela_scene::load_scene(scene).map_err(|e| format!("{prog}: fatal - {e}"))?;
    let world = World::build(s, &raypath).map_err(|e| format!("{prog}: fatal - {e}"))?;
    let warn = params.warnings;
    if warn && params.af.is_some() {
        eprintln!("{prog}: warning - ambient files (-af) are not supported yet; the irradiance cache is kept in memory only");
    }
    let r = Renderer::new(world, params, &raypath).map_err(|e| format!("{prog}: fatal - {e}"))?;
    if warn {
        for w in &r.warnings { eprintln!("{prog}: warning - {w}"); }
    }
    Ok(r)
}

/// Seed for the random streams: the clock with `-u+`, 0 with `-u-`.
pub fn seed(uncorrelated: bool) -> u64 {
    if !uncorrelated { return 0; }
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(1)
}

/// Worker threads: `-n N` if given, else all cores.
pub fn threads(argv: &[String], nproc: usize) -> usize {
    if argv.iter().any(|a| a == "-n") { nproc.max(1) } else { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) }
}

/// The automatic choice (no `-g`) uses a hardware GPU only when this is set:
/// the GPU path is correct but not yet faster than the CPU (docs/performance.md),
/// and probing adapters and compiling kernels costs 0.1-1 s per run.
const GPU_BY_DEFAULT: bool = false;

/// Choose the backend: `-g-` CPU, `-g+` a GPU (software adapters such as
/// lavapipe allowed; an error naming the reason if none), default the CPU for
/// now (see [`GPU_BY_DEFAULT`]; when enabled: a hardware GPU when one is present
/// and the scene and options are supported, else the CPU). With
/// `CANDELA_VERBOSE` set, the choice is reported on stderr.
pub fn backend<'a>(prog: &str, rd: &'a Renderer, gpu: Option<bool>) -> Result<Box<dyn candela_render::Backend + 'a>, String> {
    use candela_gpu::{AdapterPolicy, GpuBackend};
    let verbose = std::env::var_os("CANDELA_VERBOSE").is_some();
    if gpu != Some(false) && std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's Vulkan drivers complain on stderr without it; nothing is written there
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let cpu = || -> Box<dyn candela_render::Backend + 'a> { Box::new(candela_render::CpuBackend::new(rd)) };
    let passes = rd.params.ab > 0 && rd.params.aa > candela_render::ray::FTINY;
    let cpu = || -> Box<dyn candela_render::Backend + 'a> {
        // CANDELA_AMB=passes: the irradiance cache built in passes, as the GPU builds it (amb_passes.rs)
        if passes && std::env::var("CANDELA_AMB").as_deref() == Ok("passes") {
            Box::new(candela_render::amb_passes::PassBackend::new(rd, candela_render::amb_passes::CpuPassTracer::new(rd)))
        } else { cpu() }
    };
    let chosen: Box<dyn candela_render::Backend + 'a> = match gpu {
        Some(false) => cpu(),
        Some(true) => match GpuBackend::new(rd, AdapterPolicy::AllowSoftware) {
            Ok(g) => Box::new(g),
            Err(e) => return Err(format!("{prog}: fatal - -g+: {e}")),
        },
        None => {
            if !GPU_BY_DEFAULT {
                cpu()
            } else {
                match GpuBackend::new(rd, AdapterPolicy::HardwareOnly) {
                    Ok(g) => Box::new(g),
                    Err(e) => {
                        if verbose { eprintln!("{prog}: GPU not used: {e}"); }
                        cpu()
                    }
                }
            }
        }
    };
    if verbose { eprintln!("{prog}: rendering on {}", chosen.describe()); }
    Ok(chosen)
}
