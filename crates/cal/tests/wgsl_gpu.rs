//! Run the generated WGSL on a (software) GPU through wgpu and compare every
//! function with the CPU evaluator on random channel / argument sets.
//! Skipped (with a message) when no Vulkan adapter is available.

mod wgsl_common;

use candela_cal::wgsl::generate;
use candela_cal::{CalLibrary, SimpleEnv};
use wgpu::util::DeviceExt;
use wgsl_common::*;

const NS: usize = 1000;
const NIN: usize = 3;

fn device() -> Option<(wgpu::Device, wgpu::Queue, String)> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    let instance = wgpu::Instance::new(desc);
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
    let mut cands: Vec<_> = adapters.into_iter().map(|a| { let i = a.get_info(); (a, i) }).collect();
    // prefer the CPU (lavapipe) adapter: deterministic, always present on CI
    cands.sort_by_key(|(_, i)| i.device_type != wgpu::DeviceType::Cpu);
    let (adapter, info) = cands.into_iter().next()?;
    let dd = wgpu::DeviceDescriptor {
        label: Some("cal"),
        required_features: wgpu::Features::empty(),
        required_limits: adapter.limits(),
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    };
    let (d, q) = pollster::block_on(adapter.request_device(&dd)).ok()?;
    Some((d, q, format!("{} ({:?})", info.name, info.device_type)))
}

fn storage(b: u32, ro: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding: b,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: ro },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn run(dev: &wgpu::Device, q: &wgpu::Queue, src: &str, input: &[f32], nout: usize) -> Result<Vec<u32>, String> {
    let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
    let module =
        dev.create_shader_module(wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Wgsl(src.into()) });
    let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &[storage(0, true), storage(1, false)],
    });
    let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipe = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: Some(&pl),
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(e.to_string());
    }
    let bytes: Vec<u8> = input.iter().flat_map(|x| x.to_le_bytes()).collect();
    let ib = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: &bytes,
        usage: wgpu::BufferUsages::STORAGE,
    });
    let osize = (nout * 4) as u64;
    let ob = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: osize,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let sb = dev.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: osize,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: ib.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: ob.as_entire_binding() },
        ],
    });
    let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(&pipe);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups((nout as u32 / 2).div_ceil(64), 1, 1);
    }
    enc.copy_buffer_to_buffer(&ob, 0, &sb, 0, osize);
    q.submit([enc.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    sb.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    dev.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
    rx.recv().map_err(|e| e.to_string())?.map_err(|e| e.to_string())?;
    let view = sb.slice(..).get_mapped_range().map_err(|e| e.to_string())?;
    Ok(view.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

struct Sample {
    chans: Vec<f64>,
    args: Vec<f64>,
    inputs: Vec<f64>,
}

/// Functions using `fnoise3`, a step function on a 1/2000 grid: an argument
/// computed in f32 may land on the other side of a grid line (see the wgsl module
/// docs), so up to 1% of the samples may differ more.
fn chaotic(name: &str) -> bool {
    ["dirt_", "woodpat_", "woodtex_", "adobe_", "e_fnoise3"].iter().any(|p| name.starts_with(p))
}

/// Relative tolerance (with the absolute floor 0.1 * max|value|). 1e-5, except
/// for precision-sensitive formulas evaluated in f32: fractional parts or noise
/// of coordinates that are themselves computed (woodpat's mod/tri of rings,
/// noise of f32-scaled positions) and trig of a computed argument (`cos(3*Px)`).
fn tolerance(name: &str) -> f64 {
    let loose = ["woodpat_", "woodtex_", "adobe_", "pucker_", "e_noise3", "e_cos3", "e_turb"];
    if loose.iter().any(|p| name.starts_with(p)) {
        1e-4
    } else {
        1e-5
    }
}

#[test]
fn gpu_matches_cpu() {
    let Some(mut lib) = library() else {
        println!("corpus library not found; skipped");
        return;
    };
    let Some((dev, q, name)) = device() else {
        println!("no Vulkan adapter found; GPU comparison skipped");
        return;
    };
    println!("adapter: {name}");
    let mut items = items();
    if let Ok(f) = std::env::var("CAL_WGSL_ONLY") {
        items.retain(|it| it.wname.contains(f.as_str()));
    }
    let exprs: Vec<_> = items.iter().map(|it| compile(&mut lib, it)).collect();
    let ma = 32usize;
    let stride = 37 + ma + 1 + NIN;
    let mut rng = Rng::new(12345);
    let mut samples: Vec<Vec<Sample>> = Vec::new();
    let mut outs: Vec<Vec<u32>> = Vec::new();
    let mut params = Vec::new();
    let t = std::time::Instant::now();
    for (k, it) in items.iter().enumerate() {
        // one small module per function (a single huge one exhausts lavapipe's LLVM)
        let code = generate(&lib, &[(it.wname.as_str(), &exprs[k])]).expect("generate");
        assert_eq!(code.max_args as usize, ma);
        let mut v = Vec::new();
        let mut input = Vec::new();
        for _ in 0..NS {
            let s = Sample {
                chans: f32s(&channels(&mut rng)),
                args: f32s(&it.args.gen(&mut rng)),
                inputs: f32s(&(0..NIN).map(|_| rng.u(-1., 1.) * if it.nfn == 1 { 500.0 } else { 1.0 }).collect::<Vec<_>>()),
            };
            let mut row = vec![0f32; stride];
            for (i, &c) in s.chans.iter().enumerate() {
                row[i] = c as f32;
            }
            for (i, &a) in s.args.iter().enumerate() {
                row[37 + i] = a as f32;
            }
            row[37 + ma] = s.args.len() as f32;
            for (i, &a) in s.inputs.iter().enumerate() {
                row[38 + ma + i] = a as f32;
            }
            input.extend(row);
            v.push(s);
        }
        samples.push(v);
        let np = code.params[0];
        assert!(np <= NIN);
        params.push(np);
        let args = ["a0", "a1", "a2"][..np].iter().map(|a| format!(", {a}")).collect::<String>();
        let mut src = code.source.clone();
        src.push_str(&format!(
            "\n@group(0) @binding(0) var<storage, read> inp: array<f32>;\n\
             @group(0) @binding(1) var<storage, read_write> outp: array<u32>;\n\
             @compute @workgroup_size(64)\nfn main(@builtin(global_invocation_id) gid: vec3<u32>) {{\n\
             let g = gid.x;\n if (g >= {NS}u) {{ return; }}\n let base = g * {stride}u;\n var env: CalEnv;\n\
             for (var c = 0u; c < 37u; c++) {{ env.chan[c] = inp[base + c]; }}\n\
             for (var c = 0u; c < {ma}u; c++) {{ env.arg[c] = inp[base + 37u + c]; }}\n\
             env.nargs = u32(inp[base + {na}u]);\n let a0 = inp[base + {na}u + 1u];\n let a1 = inp[base + {na}u + 2u];\n\
             let a2 = inp[base + {na}u + 3u];\n let v = {name}(&env{args});\n\
             outp[2u * g] = bitcast<u32>(v);\n outp[2u * g + 1u] = env.err;\n}}\n",
            na = 37 + ma,
            name = it.wname
        ));
        if let Ok(p) = std::env::var("CAL_WGSL_DUMP") {
            let _ = std::fs::write(format!("{p}.{}.wgsl", it.wname), &src);
        }
        let t1 = std::time::Instant::now();
        outs.push(run(&dev, &q, &src, &input, NS * 2).unwrap_or_else(|e| panic!("{}: {e}", it.wname)));
        if std::env::var("CAL_WGSL_TIME").is_ok() {
            eprintln!("{}: {:.2} s, {} bytes", it.wname, t1.elapsed().as_secs_f64(), src.len());
        }
    }
    println!("GPU: {:.2} s (compile + run, {} modules)", t.elapsed().as_secs_f64(), items.len());
    // compare
    let mut bad = Vec::new();
    println!("relative difference, absolute floor 0.1 * max|value| of the function; errs = CPU Err count;");
    println!("err mis = samples where exactly one of CPU / GPU failed; outliers = beyond the tolerance");
    println!("{:<24} {:>10} {:>8} {:>8} {:>8}", "function", "max rel", "errs", "err mis", "outliers");
    for (k, it) in items.iter().enumerate() {
        let e = &exprs[k];
        let cpu: Vec<Result<f64, String>> = samples[k]
            .iter()
            .map(|s| {
                let env = SimpleEnv { chans: s.chans.clone(), args: s.args.clone() };
                CalLibrary::eval_fn(&lib, e, &env, &s.inputs[..params[k]]).map_err(|e| e.0)
            })
            .collect();
        let scale = cpu.iter().filter_map(|r| r.as_ref().ok()).fold(0f64, |m, v| m.max(v.abs()));
        let floor = (0.1 * scale).max(1e-30);
        let mut maxrel = 0f64;
        let mut nerr = 0;
        let mut errmis = 0;
        let mut outl = 0;
        let mut worst = String::new();
        for (i, c) in cpu.iter().enumerate() {
            let g = f32::from_bits(outs[k][2 * i]) as f64;
            let gerr = outs[k][2 * i + 1];
            match c {
                Err(_) => {
                    nerr += 1;
                    if gerr == 0 {
                        errmis += 1;
                    }
                }
                Ok(c) => {
                    if gerr != 0 {
                        errmis += 1;
                        continue;
                    }
                    let rel = (g - c).abs() / c.abs().max(floor);
                    if rel > tolerance(&it.wname) {
                        outl += 1;
                    }
                    if rel > maxrel {
                        maxrel = rel;
                        worst = format!("cpu {c} gpu {g} chans {:?} args {:?}", &samples[k][i].chans[..9], samples[k][i].args);
                    }
                }
            }
        }
        println!("{:<24} {:>10.2e} {:>8} {:>8} {:>8}", it.wname, maxrel, nerr, errmis, outl);
        let ok = errmis == 0 && (outl == 0 || (chaotic(&it.wname) && outl <= NS / 100));
        if !ok {
            bad.push(format!("{}: max rel {maxrel:.2e}, {outl} outliers, {errmis} error mismatches; worst: {worst}", it.wname));
        }
    }
    assert!(bad.is_empty(), "\n{}", bad.join("\n"));
}
