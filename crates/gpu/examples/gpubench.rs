//! Benchmark: the GPU backend against the CPU backend on corpus cases.
//!
//! `gpubench [--corpus DIR] [--reps N] [--threads N] [--seed N] [--dump DIR] [--no-cpu] [--opts "-ab 3 -ad 1024 -as 0 -aa 0 -lw 1e-4"] CASE...`
//!
//! For each case: irradiance (-I) at the case's sensors, each repeated N
//! times, through the GPU and the CPU with the same options; prints one
//! line per case: rays, seconds, rays/s, mean lux of both. `--dump DIR`
//! writes each sensor's lux (mean over the repetitions) to
//! `DIR/<case>_gpu.txt` and `DIR/<case>_cpu.txt`, one line per sensor, for
//! error figures against a converged reference (scripts/gpu-check.sh).

use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{Backend, CpuBackend, PrimaryRay, RenderParams, TraceMode, Traced};
use candela_scene::RayPath;
use glam::DVec3;
use std::path::PathBuf;

fn lum(v: DVec3) -> f64 { 179.0 * (0.265 * v.x + 0.670 * v.y + 0.065 * v.z) }

fn scene_files(dir: &PathBuf) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(dir.join("case.toml")).map_err(|e| format!("{}: {e}", dir.display()))?;
    let sec = text.split("[scene]").nth(1).ok_or("no [scene]")?;
    let line = sec.lines().find(|l| l.trim_start().starts_with("files")).ok_or("no files")?;
    let inner = line.split('[').nth(1).and_then(|s| s.split(']').next()).ok_or("bad files")?;
    Ok(inner.split(',').map(|s| s.trim().trim_matches('"').to_string()).filter(|s| !s.is_empty()).collect())
}

fn apply_opts(p: &mut RenderParams, opts: &str) -> Result<(), String> {
    let w: Vec<&str> = opts.split_whitespace().collect();
    let mut i = 0;
    while i < w.len() {
        let v = w.get(i + 1).ok_or_else(|| format!("{} needs a value", w[i]))?;
        let f: f64 = v.parse().map_err(|_| format!("bad value {v}"))?;
        match w[i] {
            "-ab" => p.ab = f as i32, "-ad" => p.ad = f as i32, "-as" => p.as_ = f as i32, "-aa" => p.aa = f,
            "-lw" => p.lw = f, "-lr" => p.lr = f as i32, "-ds" => p.ds = f, "-dj" => p.dj = f, "-dt" => p.dt = f,
            "-dc" => p.dc = f, "-ar" => p.ar = f as i32, "-st" => p.st = f, "-ss" => p.ss = f,
            o => return Err(format!("unknown option {o}")),
        }
        i += 2;
    }
    Ok(())
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut corpus = PathBuf::from(std::env::var("CANDELA_CORPUS").unwrap_or_else(|_| "/work/shared/corpus".into()));
    let (mut reps, mut threads, mut opts, mut cases, mut nocpu) = (4usize, 0usize, "-ab 3 -ad 1024 -as 0 -aa 0 -lw 1e-4".to_string(), Vec::new(), false);
    let mut dump: Option<PathBuf> = None;
    let mut seed = 1u64;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--corpus" => corpus = PathBuf::from(args.next().unwrap_or_default()),
            "--reps" => reps = args.next().and_then(|s| s.parse().ok()).unwrap_or(4),
            "--threads" => threads = args.next().and_then(|s| s.parse().ok()).unwrap_or(0),
            "--opts" => opts = args.next().unwrap_or_default(),
            "--no-cpu" => nocpu = true,
            "--dump" => dump = args.next().map(PathBuf::from),
            "--seed" => seed = args.next().and_then(|s| s.parse().ok()).unwrap_or(1),
            c => cases.push(c.to_string()),
        }
    }
    println!("case           rays  GPU_s    CPU_s    GPU_rays/s  CPU_rays/s  speedup  lux_GPU    lux_CPU    failed");
    for case in cases {
        let dir = corpus.join(&case);
        let res = (|| -> Result<String, String> {
            let files = scene_files(&dir)?;
            let old = std::env::current_dir().map_err(|e| e.to_string())?;
            std::env::set_current_dir(&dir).map_err(|e| e.to_string())?;
            let raypath = RayPath::parse(&format!(".:{}", corpus.join("radlib").display()));
            let mut p = RenderParams::rtrace();
            apply_opts(&mut p, &opts)?;
            p.nproc = threads;
            p.seed = seed;
            let s = candela_scene::load_scene(&files).map_err(|e| e.to_string());
            let _ = std::env::set_current_dir(&old);
            let s = s?;
            let _ = std::env::set_current_dir(&dir);
            let w = candela_geom::World::build(s, &raypath).map_err(|e| e.to_string());
            let rd = w.and_then(|w| candela_render::Renderer::new(w, p, &raypath).map_err(|e| e.to_string()));
            let _ = std::env::set_current_dir(&old);
            let mut rd = rd?;
            let text = std::fs::read_to_string(dir.join("sensors_irr.pts")).map_err(|e| e.to_string())?;
            let sens: Vec<(DVec3, DVec3)> = text.lines().filter_map(|l| {
                let v: Vec<f64> = l.split_whitespace().filter_map(|x| x.parse().ok()).collect();
                (v.len() >= 6).then(|| (DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5]).normalize()))
            }).collect();
            let mut rays = Vec::new();
            for k in 0..reps { for (i, &(o, d)) in sens.iter().enumerate() { rays.push(PrimaryRay { org: o, dir: d, rmax: 0.0, index: (k * sens.len() + i) as u64 }); } }
            let g0 = GpuBackend::new(&rd, AdapterPolicy::AllowSoftware).map_err(|e| e.to_string())?;
            // -aa > 0: the irradiance cache built in passes, the GPU tracing (as `candela rtrace -g+` does)
            let passes = g0.needs_passes();
            let gpu: Box<dyn Backend + '_> = if passes { Box::new(candela_render::amb_passes::PassBackend::new(&rd, g0)) } else { Box::new(g0) };
            eprintln!("{case}: {}", gpu.describe());
            let mut g = vec![Traced::default(); rays.len()];
            let t0 = std::time::Instant::now();
            gpu.trace_batch(&rays, TraceMode::IrradianceAtOrigin, &mut g);
            let tg = t0.elapsed().as_secs_f64();
            let mg = g.iter().map(|t| lum(t.value)).sum::<f64>() / rays.len() as f64;
            let failed = g.iter().filter(|t| t.failed).count();
            let per_sensor = |v: &[Traced]| -> String {
                (0..sens.len()).map(|i| format!("{:.6}\n", (0..reps).map(|k| lum(v[k * sens.len() + i].value)).sum::<f64>() / reps as f64)).collect()
            };
            if let Some(d) = &dump { let _ = std::fs::write(d.join(format!("{case}_gpu.txt")), per_sensor(&g)); }
            // the CPU starts with an empty irradiance cache, as the GPU did
            drop(gpu);
            rd.ambcache = Default::default();
            let (tc, mc) = if nocpu { (f64::NAN, f64::NAN) } else {
                let cpu = CpuBackend::new(&rd);
                let mut c = vec![Traced::default(); rays.len()];
                let t0 = std::time::Instant::now();
                cpu.trace_batch(&rays, TraceMode::IrradianceAtOrigin, &mut c);
                if let Some(d) = &dump { let _ = std::fs::write(d.join(format!("{case}_cpu.txt")), per_sensor(&c)); }
                (t0.elapsed().as_secs_f64(), c.iter().map(|t| lum(t.value)).sum::<f64>() / rays.len() as f64)
            };
            let n = rays.len() as f64;
            Ok(format!("{case:<14} {:>5} {tg:>8.3} {tc:>8.3} {:>11.1} {:>11.1} {:>8.2} {mg:>10.3} {mc:>10.3} {failed}",
                rays.len(), n / tg, n / tc, tc / tg))
        })();
        match res { Ok(l) => println!("{l}"), Err(e) => println!("{case:<14} error: {e}") }
    }
}
