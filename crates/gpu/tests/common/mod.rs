//! Shared helpers for the GPU tests: corpus cases, rays, statistics.
#![allow(dead_code)]

use candela_render::{PrimaryRay, Renderer, RenderParams};
use candela_scene::RayPath;
use glam::DVec3;
use std::path::PathBuf;
use std::sync::Mutex;

/// Scene loading changes the working directory: one at a time.
pub static CWD: Mutex<()> = Mutex::new(());

/// The corpus directory (`CANDELA_CORPUS`, default /work/shared/corpus).
pub fn corpus() -> PathBuf {
    PathBuf::from(std::env::var("CANDELA_CORPUS").unwrap_or_else(|_| "/work/shared/corpus".into()))
}

/// `[scene] files` of a case.toml.
pub fn scene_files(case: &str) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(corpus().join(case).join("case.toml")).ok()?;
    let sec = text.split("[scene]").nth(1)?;
    let line = sec.lines().find(|l| l.trim_start().starts_with("files"))?;
    let inner = line.split('[').nth(1)?.split(']').next()?;
    Some(inner.split(',').map(|s| s.trim().trim_matches('"').to_string()).filter(|s| !s.is_empty()).collect())
}

/// Make Radiance's helper programs (xform, gensky) findable if pyradiance is installed.
fn setup_path() {
    if let Ok(env) = std::fs::read_to_string("/work/radenv.sh") {
        for part in env.split_whitespace() {
            if let Some(p) = part.strip_prefix("PATH=") {
                let first = p.split(':').next().unwrap_or("");
                let cur = std::env::var("PATH").unwrap_or_default();
                if !cur.contains(first) { unsafe { std::env::set_var("PATH", format!("{first}:{cur}")); } }
            }
        }
    }
}

/// Load a case into a renderer with `params` (None if the case is unavailable).
pub fn load(case: &str, params: RenderParams) -> Option<Renderer> {
    let _g = CWD.lock().unwrap_or_else(|e| e.into_inner());
    let files = scene_files(case)?;
    let dir = corpus().join(case);
    if !dir.is_dir() { return None; }
    setup_path();
    let old = std::env::current_dir().ok()?;
    std::env::set_current_dir(&dir).ok()?;
    let raypath = RayPath::parse(&format!(".:{}", corpus().join("radlib").display()));
    let res = (|| {
        let s = candela_scene::load_scene(&files).map_err(|e| e.to_string())?;
        let w = candela_geom::World::build(s, &raypath).map_err(|e| e.to_string())?;
        Renderer::new(w, params, &raypath).map_err(|e| e.to_string())
    })();
    let _ = std::env::set_current_dir(old);
    match res {
        Ok(r) => Some(r),
        Err(e) => { eprintln!("{case}: cannot load: {e}"); None }
    }
}

/// Rays of a 6-column file (`x y z dx dy dz`).
pub fn read_rays(case: &str, file: &str) -> Vec<(DVec3, DVec3)> {
    let text = std::fs::read_to_string(corpus().join(case).join(file)).unwrap_or_default();
    text.lines().filter_map(|l| {
        let v: Vec<f64> = l.split_whitespace().filter_map(|x| x.parse().ok()).collect();
        if v.len() < 6 { return None; }
        let d = DVec3::new(v[3], v[4], v[5]);
        if d.length() == 0.0 { return None; }
        Some((DVec3::new(v[0], v[1], v[2]), d.normalize()))
    }).collect()
}

/// Primary rays numbered from 0.
pub fn primaries(rays: &[(DVec3, DVec3)]) -> Vec<PrimaryRay> {
    rays.iter().enumerate().map(|(i, &(o, d))| PrimaryRay { org: o, dir: d, rmax: 0.0, index: i as u64 }).collect()
}

/// Random unit vector.
pub fn rand_dir(r: &mut candela_render::rng::Rng) -> DVec3 {
    loop {
        let v = DVec3::new(2.0 * r.f64() - 1.0, 2.0 * r.f64() - 1.0, 2.0 * r.f64() - 1.0);
        let l = v.length();
        if l > 0.05 && l <= 1.0 { return v / l; }
    }
}

/// Open the GPU allowing lavapipe; None (test skipped) if there is none.
pub fn gpu_ok() -> bool {
    match candela_gpu::GpuContext::open(candela_gpu::AdapterPolicy::AllowSoftware) {
        Ok(c) => { eprintln!("GPU: {}", c.describe()); true }
        Err(e) => { eprintln!("skipped: {e}"); false }
    }
}
