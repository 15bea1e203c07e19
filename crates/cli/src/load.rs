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
