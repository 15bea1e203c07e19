//! `candela rtrace`: Radiance's rtrace driver. Reads rays from standard input,
//! traces them in batches on the chosen backend and writes records in input
//! order; a zero-direction ray (or the `-x` interval) flushes the batch.

use crate::load;
use crate::options::{self, Parsed, RtraceArgs};
use candela_io::rayio::{self, Field, Format, RayReader, RayRecord, ValueWriter};
use candela_render::{PrimaryRay, Renderer, TraceMode, Traced};
use glam::DVec3;
use std::io::Write;

/// Entry point; `argv[0]` is the program name used in messages.
pub fn main(argv: &[String]) -> i32 {
    let parsed = match options::parse_rtrace(argv) {
        Ok(p) => p,
        Err(e) => { eprintln!("{e}"); return 1; }
    };
    match parsed {
        Parsed::Defaults(s) => { print!("{s}"); 0 }
        Parsed::Version(s) => { print!("{s}"); 0 }
        Parsed::Features { stdout, error } => {
            print!("{stdout}");
            match error { Some(e) => { eprint!("{e}"); 1 } None => 0 }
        }
        Parsed::Run(a) => {
            let efile = a.error_file.clone();
            let banner = a.error_banner(std::process::id());
            match run(a, argv) {
                Ok(()) => 0,
                Err(e) => {
                    let code = load::exit_code(&e);
                    // -e file: messages are appended there (with Radiance's banner)
                    match efile.as_deref().and_then(|f| std::fs::OpenOptions::new().create(true).append(true).open(f).ok()) {
                        Some(mut f) => { let _ = writeln!(f, "{banner}{e}"); }
                        None => eprintln!("{e}"),
                    }
                    code
                }
            }
        }
    }
}

const BATCH: usize = 4096;

fn run(mut a: RtraceArgs, argv: &[String]) -> Result<(), String> {
    if a.params.warnings { for w in &a.warnings { eprint!("{w}"); } }
    let tracing = a.output.trace_mode();
    if tracing && a.output.trace_fields.iter().any(|f| matches!(f, Field::Contribution | Field::Coefficient)) {
        return Err("rtrace: fatal - trace output of V and W (-o...tV, tW) is not supported by candela yet".into());
    }
    a.params.seed = load::seed(a.params.uncorrelated);
    a.params.eff_dist = a.output.fields.contains(&Field::LengthEff);
    a.params.nproc = load::threads(argv, a.params.nproc);
    if tracing { a.params.nproc = 1; }
    let mut rd = load::renderer("rtrace", &a.scene, a.params.clone())?;
    rd.follow_sources = tracing && a.output.trace_sources;
    let rd = rd;
    // outputs the GPU kernel does not compute: -g+ refuses them, the default takes the CPU
    let gpu_lacks = if tracing { Some("t") } else {
        a.output.fields.iter().find_map(|f| match f {
            Field::LocalUv => Some("c"), Field::Normal => Some("n"), Field::Mirrored => Some("r"), Field::Unmirrored => Some("x"),
            Field::MirroredLen => Some("R"), Field::UnmirroredLen => Some("X"), _ => None,
        })
    };
    let gpu = match (a.params.gpu, gpu_lacks) {
        (Some(true), Some(l)) => return Err(format!("rtrace: fatal - output '{l}' (-o{l}) is not computed by the GPU backend; use -g- (or leave -g+ out)")),
        (None, Some(_)) => Some(false),
        (g, _) => g,
    };
    let backend = load::backend("rtrace", &rd, gpu)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if a.header {
        let h = a.header_info(rd.world.header.clone(), rayio::now_secs());
        let start = candela_io::header::fd_offset(1);
        h.write(&mut out, start).map_err(|e| format!("rtrace: system error - {e}"))?;
    }
    if a.xres > 0 && a.yres > 0 {
        out.write_all(rayio::resolution_line(a.xres, a.yres).as_bytes()).map_err(|e| format!("rtrace: system error - {e}"))?;
    }
    let mode = if a.output.cast_only { TraceMode::CastOnly } else if a.irr_input { TraceMode::IrradianceAtOrigin } else { TraceMode::Value };
    let writer = ValueWriter::new(a.out_fmt, a.out_color.clone());
    let stdin = std::io::stdin();
    let mut reader = RayReader::new(stdin.lock(), a.in_fmt).map_err(|e| format!("rtrace: {e}"))?;
    let limit: u64 = if a.yres > 0 { if a.xres > 1 { (a.xres * a.yres) as u64 } else { a.yres as u64 } } else { u64::MAX };
    let flush_every: usize = if a.xres > 0 && (a.yres <= 0 || a.xres <= 1) { a.xres as usize } else { 0 };
    let mut batch: Vec<PrimaryRay> = Vec::with_capacity(BATCH);
    let mut inputs: Vec<([f64; 3], [f64; 3])> = Vec::with_capacity(BATCH);
    let mut results: Vec<Traced> = Vec::new();
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
    let mut index: u64 = 0;
    let mut nread: u64 = 0;
    let mut since_flush = 0usize;
    let mut last = ([0.0; 3], [0.0; 3]);
    let mut computed = false;
    let emit = |batch: &mut Vec<PrimaryRay>, inputs: &mut Vec<([f64; 3], [f64; 3])>, results: &mut Vec<Traced>, buf: &mut Vec<u8>| {
        if batch.is_empty() { return; }
        results.clear();
        results.resize(batch.len(), Traced::default());
        if tracing {
            // trace mode: one ray at a time on this thread, every ray of its tree printed
            // (children first, one TAB per depth), then the ray's own record
            let mut t = candela_render::trace::Tls::new(rd.sources.list.len());
            for (k, (pr, (o, d))) in batch.iter().zip(inputs.iter()).enumerate() {
                t.trace_out = Some(Vec::new());
                let tr = rd.trace_primary(pr, mode, &mut t);
                for (depth, rec, od, w) in t.trace_out.take().unwrap_or_default() {
                    write_trace_rec(&rd, &writer, &a, buf, depth as usize, &rec, od, w);
                }
                write_traced(&rd, &writer, &a, buf, *o, *d, &tr);
                results[k] = tr;
            }
        } else {
            backend.trace_batch(batch, mode, results);
            for (t, (o, d)) in results.iter().zip(inputs.iter()) {
                write_traced(&rd, &writer, &a, buf, *o, *d, t);
            }
        }
        batch.clear();
        inputs.clear();
    };
    loop {
        if nread >= limit { break; }
        let ray = match reader.next_ray() {
            Ok(Some(r)) => r,
            Ok(None) => {
                if limit != u64::MAX && nread < limit && a.params.warnings { eprintln!("rtrace: warning - unexpected EOF on input"); }
                break;
            }
            Err(e) => return Err(format!("rtrace: system error - read error on input: {e}")),
        };
        nread += 1;
        let org = [ray[0], ray[1], ray[2]];
        let mut dir = [ray[3], ray[4], ray[5]];
        if !ray.iter().all(|v| v.is_finite()) {
            return Err("rtrace: fatal - non-finite number in ray input".into());
        }
        let len = rayio::normalize(&mut dir);
        if len == 0.0 {
            // flush request: finish the batch, write a bogus record, flush
            emit(&mut batch, &mut inputs, &mut results, &mut buf);
            let rec = RayRecord::bogus(last.0, last.1);
            writer.write_record(&mut buf, &a.output.fields, &rec, 0);
            out.write_all(&buf).map_err(|e| format!("rtrace: system error - write error: {e}"))?;
            buf.clear();
            if computed { out.flush().map_err(|e| format!("rtrace: system error - {e}"))?; computed = false; }
            since_flush = 0;
            continue;
        }
        last = (org, dir);
        computed = true;
        batch.push(PrimaryRay { org: DVec3::from_array(org), dir: DVec3::from_array(dir), rmax: if a.limit_dist { len } else { 0.0 }, index });
        inputs.push((org, dir));
        index += 1;
        since_flush += 1;
        let flush_now = flush_every > 0 && since_flush >= flush_every;
        if batch.len() >= BATCH || flush_now {
            emit(&mut batch, &mut inputs, &mut results, &mut buf);
            out.write_all(&buf).map_err(|e| format!("rtrace: system error - write error: {e}"))?;
            buf.clear();
            if flush_now {
                out.flush().map_err(|e| format!("rtrace: system error - {e}"))?;
                since_flush = 0;
                computed = false;
            }
        }
    }
    emit(&mut batch, &mut inputs, &mut results, &mut buf);
    out.write_all(&buf).map_err(|e| format!("rtrace: system error - write error: {e}"))?;
    out.flush().map_err(|e| format!("rtrace: system error - {e}"))?;
    rd.ambcache.sync().map_err(|e| e.message("rtrace"))?;
    if a.params.warnings { for w in rd.ambcache.take_warnings() { eprintln!("rtrace: warning - {w}"); } }
    if std::env::var_os("CANDELA_STATS").is_some() {
        eprintln!("rtrace: stats - {} ambient records, {} sources, {} records loaded from and {} written to the ambient file, {} added there by other processes",
            rd.ambcache.len(), rd.sources.list.len(), rd.ambcache.loaded(), rd.ambcache.written(), rd.ambcache.foreign());
        if let Some(p) = std::env::var_os("CANDELA_AMBDUMP") { let _ = std::fs::write(p, rd.ambcache.dump()); }
    }
    let nf = rd.failures.load(std::sync::atomic::Ordering::Relaxed);
    if nf > 0 && a.params.warnings {
        eprintln!("rtrace: warning - {nf} ray(s) failed (non-finite value); written as 0");
    }
    let _ = Format::Ascii;
    Ok(())
}

fn write_traced(rd: &Renderer, w: &ValueWriter, a: &RtraceArgs, buf: &mut Vec<u8>, org: [f64; 3], dir: [f64; 3], t: &Traced) {
    let objs = &rd.world.objects;
    let name = |i: u32| objs.get(i as usize).map(|o| o.name.as_str());
    let surface = if t.obj == u32::MAX { None } else { name(t.obj) };
    let (modifier, material) = if surface.is_none() { (None, None) } else if t.modifier == u32::MAX { (Some("void"), Some("void")) } else {
        let mat = rd.mods.find_material(t.modifier).and_then(name).unwrap_or("void");
        (name(t.modifier), Some(mat))
    };
    let rec = RayRecord {
        org, dir,
        value: t.value.to_array(),
        weight: 1.0,
        coef: [1.0; 3],
        length_eff: t.dist_eff,
        length_first: t.dist_first,
        uv: t.uv,
        point: t.point.to_array(),
        // no object: Radiance prints zero normals
        normal_pert: if surface.is_some() { t.normal_pert.to_array() } else { [0.0; 3] },
        normal: if surface.is_some() { t.normal.to_array() } else { [0.0; 3] },
        surface, modifier, material,
        mirrored: t.mirrored.to_array(),
        mirrored_len: t.dist_mirrored,
        unmirrored_len: t.dist_unmirrored,
    };
    w.write_record(buf, &a.output.fields, &rec, 0);
}

#[allow(clippy::too_many_arguments)]
fn write_trace_rec(rd: &Renderer, w: &ValueWriter, a: &RtraceArgs, buf: &mut Vec<u8>, depth: usize, t: &Traced, od: [f64; 6], weight: f64) {
    let objs = &rd.world.objects;
    let name = |i: u32| objs.get(i as usize).map(|o| o.name.as_str());
    let surface = if t.obj == u32::MAX { None } else { name(t.obj) };
    let (modifier, material) = if surface.is_none() { (None, None) } else if t.modifier == u32::MAX { (Some("void"), Some("void")) } else {
        let mat = rd.mods.find_material(t.modifier).and_then(name).unwrap_or("void");
        (name(t.modifier), Some(mat))
    };
    let rec = RayRecord {
        org: [od[0], od[1], od[2]], dir: [od[3], od[4], od[5]],
        value: t.value.to_array(), weight, coef: [1.0; 3],
        length_eff: t.dist_eff, length_first: t.dist_first, uv: t.uv,
        point: t.point.to_array(),
        normal_pert: if surface.is_some() { t.normal_pert.to_array() } else { [0.0; 3] },
        normal: if surface.is_some() { t.normal.to_array() } else { [0.0; 3] },
        surface, modifier, material,
        mirrored: t.mirrored.to_array(), mirrored_len: t.dist_mirrored, unmirrored_len: t.dist_unmirrored,
    };
    w.write_record(buf, &a.output.trace_fields, &rec, depth);
}
