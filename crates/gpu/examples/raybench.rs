//! Traversal micro-benchmark: nearest-hit rays per second on the GPU
//! ([`GpuIntersector::bench`], the `bench_main` kernel: each thread traces many
//! rays derived from one input ray and writes one record, so host transfers do
//! not count) next to the CPU's `World::intersect` on all cores (rayon).
//!
//! `raybench [--corpus DIR] [--case NAME] [--size 1024] [--per-thread N] [--reps N] [--cpu-sample N] [--list]`
//!
//! Primary rays: the case's view (`[view] options` of case.toml, e.g. `-vf inside.vf`)
//! at `--size`² pixels; primary mode re-traces each with about a pixel's jitter,
//! diffuse mode traces cosine-distributed rays from its hit point (the hit points
//! come from the `cast` kernel, untimed). `--list` prints the surface counts of
//! every corpus case. Default case: rt_mesh, the largest corpus scene by surfaces
//! traced (see `--list`). Defaults on a software adapter (lavapipe): `--size 128
//! --per-thread 8 --reps 1`; on hardware `--size 1024 --per-thread 64 --reps 5`.

use candela_geom::{SurfKind, World};
use candela_gpu::{AdapterPolicy, BenchMode, GpuIntersector};
use candela_render::PrimaryRay;
use candela_scene::RayPath;
use glam::DVec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

fn scene_files(dir: &Path) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(dir.join("case.toml")).map_err(|e| format!("{}: {e}", dir.display()))?;
    let sec = text.split("[scene]").nth(1).ok_or("no [scene]")?;
    let line = sec.lines().find(|l| l.trim_start().starts_with("files")).ok_or("no files")?;
    let inner = line.split('[').nth(1).and_then(|s| s.split(']').next()).ok_or("bad files")?;
    Ok(inner.split(',').map(|s| s.trim().trim_matches('"').to_string()).filter(|s| !s.is_empty()).collect())
}

/// `[view] options = "..."` of case.toml.
fn view_options(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("case.toml")).ok()?;
    let sec = text.split("[view]").nth(1)?;
    let sec = sec.split("\n[").next()?;
    let line = sec.lines().find(|l| l.trim_start().starts_with("options"))?;
    Some(line.split('"').nth(1)?.to_string())
}

/// Load a case's world (in its directory, with `radlib` on the ray path) and its view.
fn load(corpus: &Path, case: &str, want_view: bool) -> Result<(World, Option<candela_io::view::View>), String> {
    let dir = corpus.join(case);
    let files = scene_files(&dir)?;
    let old = std::env::current_dir().map_err(|e| e.to_string())?;
    std::env::set_current_dir(&dir).map_err(|e| e.to_string())?;
    let res = (|| {
        let raypath = RayPath::parse(&format!(".:{}", corpus.join("radlib").display()));
        let s = candela_scene::load_scene(&files).map_err(|e| e.to_string())?;
        let w = World::build(s, &raypath).map_err(|e| e.to_string())?;
        let view = if want_view {
            let opts = view_options(&dir).ok_or("no [view] options in case.toml")?;
            let args: Vec<String> = opts.split_whitespace().map(String::from).collect();
            let mut v = candela_io::view::View::default();
            let mut i = 0;
            while i < args.len() {
                let n = candela_io::view::parse_view_arg(&mut v, &args[i..])?;
                if n == 0 { return Err(format!("bad view option {}", args[i])); }
                i += n;
            }
            v.setup()?;
            Some(v)
        } else { None };
        Ok((w, view))
    })();
    let _ = std::env::set_current_dir(old);
    res
}

/// (unique surfaces, unique mesh triangles, instances, surfaces traced through the instances).
fn counts(w: &World) -> (usize, usize, usize, usize) {
    let nonin = |g: &candela_geom::Geometry| g.surfaces.iter().filter(|s| s.kind() != SurfKind::Instance).count();
    let uniq: usize = w.geoms.iter().map(nonin).sum();
    let tris: usize = w.geoms.iter().map(|g| g.mesh_tris.len()).sum();
    let g0 = &w.geoms[0];
    let eff = nonin(g0) + g0.instances.iter().map(|i| nonin(&w.geoms[i.geom as usize])).sum::<usize>();
    (uniq, tris, g0.instances.len(), eff)
}

/// Unit vectors perpendicular to unit `n`.
fn onb(n: DVec3) -> (DVec3, DVec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), DVec3::new(b, s + n.y * n.y * a, -n.y))
}

/// CPU rays/s of `World::intersect` on all cores, and the hit fraction.
fn cpu_rate(w: &World, rays: &[(DVec3, DVec3)]) -> (f64, f64, f64) {
    let t0 = std::time::Instant::now();
    let hits: usize = rays.par_iter().map(|&(o, d)| w.intersect(o, d, 1e10).is_some() as usize).sum();
    let dt = t0.elapsed().as_secs_f64();
    (rays.len() as f64 / dt, dt, hits as f64 / rays.len().max(1) as f64)
}

const USAGE: &str = "usage: raybench [--corpus DIR] [--case NAME] [--size N] [--per-thread N] [--reps N] [--cpu-sample N] [--list]";

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mut corpus = PathBuf::from(std::env::var("CANDELA_CORPUS").unwrap_or_else(|_| "/work/shared/corpus".into()));
    let (mut case, mut size, mut per, mut reps, mut sample, mut list) = ("rt_mesh".to_string(), None, None, None, 1usize << 18, false);
    let mut i = 0;
    let val = |i: usize| -> &str { argv.get(i + 1).map(|s| s.as_str()).unwrap_or_else(|| { eprintln!("{} needs a value\n{USAGE}", argv[i]); std::process::exit(2) }) };
    let num = |i: usize| -> usize { val(i).parse().unwrap_or_else(|_| { eprintln!("{} needs a number\n{USAGE}", argv[i]); std::process::exit(2) }) };
    while i < argv.len() {
        match argv[i].as_str() {
            "--corpus" => corpus = PathBuf::from(val(i)),
            "--case" => case = val(i).to_string(),
            "--size" => size = Some(num(i)),
            "--per-thread" => per = Some(num(i) as u32),
            "--reps" => reps = Some(num(i) as u32),
            "--cpu-sample" => sample = num(i),
            "--list" => { list = true; i += 1; continue; }
            o => { eprintln!("unknown argument {o}\n{USAGE}"); std::process::exit(2) }
        }
        i += 2;
    }
    // absolute: scene loading changes the working directory
    if let Ok(c) = std::fs::canonicalize(&corpus) { corpus = c; }
    if list {
        println!("case             surfaces  mesh_tris  instances  traced_surfaces");
        let mut names: Vec<String> = std::fs::read_dir(&corpus).map(|d| d.filter_map(|e| e.ok()).filter(|e| e.path().join("case.toml").is_file())
            .map(|e| e.file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default();
        names.sort();
        for c in names {
            match load(&corpus, &c, false) {
                Ok((w, _)) => { let (u, t, n, e) = counts(&w); println!("{c:<16} {u:>9} {t:>10} {n:>10} {e:>16}"); }
                Err(e) => println!("{c:<16} error: {e}"),
            }
        }
        return;
    }
    if let Err(e) = run(&corpus, &case, size, per, reps, sample) {
        eprintln!("raybench: {case}: {e}");
        println!("raybench: {case}: error: {e}");
        std::process::exit(1);
    }
}

fn run(corpus: &Path, case: &str, size: Option<usize>, per: Option<u32>, reps: Option<u32>, sample: usize) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    let (w, view) = load(corpus, case, true)?;
    let view = view.ok_or("no view")?;
    let (uniq, tris, ninst, eff) = counts(&w);
    let tload = t0.elapsed().as_secs_f64();
    let t0 = std::time::Instant::now();
    let gi = GpuIntersector::new(&w, AdapterPolicy::AllowSoftware).map_err(|e| e.to_string())?;
    let tup = t0.elapsed().as_secs_f64();
    let soft = gi.is_software();
    let size = size.unwrap_or(if soft { 128 } else { 1024 }).max(1);
    let per = per.unwrap_or(if soft { 8 } else { 64 }).max(1);
    let reps = reps.unwrap_or(if soft { 1 } else { 5 }).max(1);
    // primary rays of the view, pixel centres of a size x size (aspect-corrected) image
    let (_, xr, yr) = candela_io::view::normaspect(view.aspect(), 1.0, size, size);
    let mut rays = Vec::with_capacity(xr * yr);
    for py in 0..yr {
        for px in 0..xr {
            if let Some((o, d, rmax)) = view.ray((px as f64 + 0.5) / xr as f64, (py as f64 + 0.5) / yr as f64) {
                rays.push(PrimaryRay { org: DVec3::from_array(o), dir: DVec3::from_array(d), rmax, index: rays.len() as u64 });
            }
        }
    }
    let jitter = (view.hn2.sqrt() / xr as f64) as f32;
    println!("raybench: case {case}: {uniq} surfaces ({tris} mesh triangles), {ninst} instances, {eff} surfaces traced through them; \
        view {xr}x{yr}, {per} rays per thread, {reps} reps; loaded in {tload:.1}s, GPU upload {tup:.1}s");
    println!("raybench: GPU {}; CPU {} threads", gi.describe(), rayon::current_num_threads());
    let prim = gi.bench(&rays, BenchMode::Primary { jitter }, per, reps).map_err(|e| e.to_string())?;
    let diff = gi.bench(&rays, BenchMode::Diffuse, per, reps).map_err(|e| e.to_string())?;
    // CPU: an evenly spread sample of the same primary rays, and cosine rays from their hits
    let step = rays.len().div_ceil(sample.max(1)).max(1);
    let cp: Vec<(DVec3, DVec3)> = rays.iter().step_by(step).map(|r| (r.org, r.dir)).collect();
    let (cpu_p, cpu_p_s, cpu_p_hit) = cpu_rate(&w, &cp);
    let hits: Vec<_> = cp.par_iter().filter_map(|&(o, d)| w.intersect(o, d, 1e10).map(|h| (h.point, if h.normal.dot(d) > 0.0 { -h.normal } else { h.normal }))).collect();
    let mut cd = Vec::with_capacity(hits.len() * 4);
    for (k, &(p, n)) in hits.iter().enumerate() {
        let mut rng = candela_render::rng::Rng::for_ray(3, k as u64);
        let (u, v) = onb(n);
        for _ in 0..4 {
            let (phi, r2) = (2.0 * std::f64::consts::PI * rng.f64(), rng.f64());
            let st = r2.sqrt();
            cd.push((p, (u * (phi.cos() * st) + v * (phi.sin() * st) + n * (1.0 - r2).max(0.0).sqrt()).normalize()));
        }
    }
    let (cpu_d, cpu_d_s, cpu_d_hit) = cpu_rate(&w, &cd);
    println!("case           surfaces  traced_surf  mode     threads       rays     GPU_s   Grays/s  estimate  timer       hit%   CPU_rays   CPU_s  CPU_Mrays/s  CPU_hit%  GPU/CPU");
    for (mode, r, est, (c, cs, ch, cn)) in [("primary", &prim, "2-4", (cpu_p, cpu_p_s, cpu_p_hit, cp.len())), ("diffuse", &diff, "1-2", (cpu_d, cpu_d_s, cpu_d_hit, cd.len()))] {
        println!("{case:<14} {uniq:>8} {eff:>12}  {mode:<8} {:>8} {:>10} {:>9.4} {:>9.4}  {est:<8}  {:<10} {:>5.1} {cn:>10} {cs:>7.3} {:>12.2} {:>9.1} {:>8.1}",
            r.threads, r.rays, r.gpu_s, r.rays_per_s() * 1e-9, r.timer, 100.0 * r.hits as f64 / r.rays.max(1) as f64,
            c * 1e-6, 100.0 * ch, r.rays_per_s() / c);
        if r.failed > 0 { println!("  {mode}: {} threads failed (BVH stack overflow)", r.failed); }
    }
    for (mode, r) in [("primary", &prim), ("diffuse", &diff)] {
        eprintln!("raybench {mode}: GPU min {:.4}s, wall-clock {:.4}s (empty dispatch {:.5}s subtracted), {} reps, checksum {:.6e}",
            r.gpu_s_min, r.wall_s, r.baseline_s, r.reps, r.tsum);
    }
    Ok(())
}
