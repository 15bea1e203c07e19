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
    let r = Renderer::new(world, params, &raypath).map_err(|e| format!("{prog}: fatal - {e}"))?;
    if warn {
        for w in &r.warnings { eprintln!("{prog}: warning - {w}"); }
    }
    // -af: records of an existing file are loaded before anything is traced (setambient)
    let aw = r.open_ambfile(prog, &scene.join(" ")).map_err(|e| e.message(prog))?;
    if warn {
        for w in &aw { eprintln!("{prog}: warning - {w}"); }
    }
    Ok(r)
}

/// Exit status for an error message: 2 for Radiance's system errors, else 1.
pub fn exit_code(msg: &str) -> i32 { if msg.contains(": system - ") { 2 } else { 1 } }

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

/// `-ab` > 0 with `-aa` > 0: the ambient needs the irradiance cache, which
/// batch backends build in passes (candela_render::amb_passes).
fn needs_passes(rd: &Renderer) -> bool { rd.params.ab > 0 && rd.params.aa > candela_render::ray::FTINY }

/// The GPU backend over every suitable device ([`candela_gpu::GpuContext::open_all`]:
/// all adapters allowed by `policy`, `CANDELA_GPU_LOGICAL=<n>` logical devices
/// per adapter, at most `CANDELA_GPUS=<n>`): one device is a plain
/// [`candela_gpu::GpuBackend`], several a [`candela_gpu::MultiBackend`].
fn gpu_backend<'a>(prog: &str, rd: &'a Renderer, policy: candela_gpu::AdapterPolicy, verbose: bool) -> Result<Box<dyn candela_render::Backend + 'a>, candela_gpu::GpuError> {
    use candela_gpu::{GpuBackend, GpuContext, MultiBackend};
    // scene support first: no device is opened for a scene the kernels cannot render
    let pk = candela_gpu::pack::pack_render(rd)?;
    let mut ctxs = GpuContext::open_all(policy)?;
    if ctxs.len() == 1 || needs_passes(rd) {
        let ctx = ctxs.swap_remove(0);
        let g = GpuBackend::with_context(rd, ctx, pk, candela_gpu::shader::KernelOpts::default())?;
        if needs_passes(rd) {
            // the irradiance cache built in passes, the GPU tracing (on one device for now)
            if verbose && !ctxs.is_empty() { eprintln!("{prog}: -aa > 0: using one of {} GPU devices", ctxs.len() + 1); }
            return Ok(Box::new(candela_render::amb_passes::PassBackend::new(rd, g)));
        }
        return Ok(Box::new(g));
    }
    let m = MultiBackend::from_contexts(rd, ctxs, &pk, candela_gpu::shader::KernelOpts::default())?;
    if verbose {
        eprintln!("{prog}: {} GPU devices, batches cut into chunks handed out dynamically:", m.len());
        for (d, g) in m.shards().iter().enumerate() { eprintln!("{prog}:   device {d}: {}", g.context().label()); }
    }
    if m.len() == 1 {
        // the others failed to set up: a single device needs no scheduler
        let g = m.into_shards().pop().expect("one");
        return Ok(Box::new(g));
    }
    Ok(Box::new(Reported { prog: prog.to_string(), verbose, m }))
}

/// A [`candela_gpu::MultiBackend`] that, with `CANDELA_VERBOSE`, says on stderr
/// at the end how the work was shared out among the devices.
struct Reported {
    prog: String,
    verbose: bool,
    m: candela_gpu::MultiBackend,
}

impl candela_render::Backend for Reported {
    fn trace_batch(&self, rays: &[candela_render::PrimaryRay], mode: candela_render::TraceMode, out: &mut [candela_render::Traced]) {
        self.m.trace_batch(rays, mode, out)
    }
    fn describe(&self) -> String { self.m.describe() }
    fn batch_hint(&self) -> usize { self.m.batch_hint() }
}

impl Drop for Reported {
    fn drop(&mut self) {
        if !self.verbose { return; }
        for l in self.m.report() { eprintln!("{}: {l}", self.prog); }
        let f = self.m.failures();
        if f > 0 { eprintln!("{}: {f} GPU ray(s) failed: {}", self.prog, self.m.fail_summary()); }
    }
}

/// Choose the backend: `-g-` CPU, `-g+` a GPU (software adapters such as
/// lavapipe allowed; an error naming the reason if none), default the CPU for
/// now (see [`GPU_BY_DEFAULT`]; when enabled: a hardware GPU when one is present
/// and the scene and options are supported, else the CPU). With
/// `CANDELA_VERBOSE` set, the choice is reported on stderr. Several GPUs (or
/// `CANDELA_GPU_LOGICAL=<n>`) are used together, see [`gpu_backend`].
pub fn backend<'a>(prog: &str, rd: &'a Renderer, gpu: Option<bool>) -> Result<Box<dyn candela_render::Backend + 'a>, String> {
    use candela_gpu::AdapterPolicy;
    let verbose = std::env::var_os("CANDELA_VERBOSE").is_some();
    if gpu != Some(false) && std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's Vulkan drivers complain on stderr without it; nothing is written there
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let cpu = || -> Box<dyn candela_render::Backend + 'a> {
        // CANDELA_AMB=passes: the irradiance cache built in passes, as the GPU builds it (amb_passes.rs)
        if needs_passes(rd) && std::env::var("CANDELA_AMB").as_deref() == Ok("passes") {
            Box::new(candela_render::amb_passes::PassBackend::new(rd, candela_render::amb_passes::CpuPassTracer::new(rd)))
        } else { Box::new(candela_render::CpuBackend::new(rd)) }
    };
    let chosen: Box<dyn candela_render::Backend + 'a> = match gpu {
        Some(false) => cpu(),
        Some(true) => match gpu_backend(prog, rd, AdapterPolicy::AllowSoftware, verbose) {
            Ok(g) => g,
            Err(e) => return Err(format!("{prog}: fatal - -g+: {e}")),
        },
        None => {
            if !GPU_BY_DEFAULT {
                cpu()
            } else {
                match gpu_backend(prog, rd, AdapterPolicy::HardwareOnly, verbose) {
                    Ok(g) => g,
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
