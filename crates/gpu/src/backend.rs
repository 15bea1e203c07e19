//! The GPU backends: [`GpuBackend`] (a [`Backend`]: the path tracer) and
//! [`GpuIntersector`] (nearest hits only, for checking against `World::intersect`).

use crate::device::{AdapterPolicy, GpuContext};
use crate::pack::{pack_geometry, pack_render, Packed};
use crate::rng::Pcg32;
use crate::shader::{generate, KernelOpts};
use crate::GpuError;
use bytemuck::{Pod, Zeroable};
use candela_geom::World;
use candela_render::{Backend, PrimaryRay, Renderer, TraceMode, Traced};
use glam::DVec3;
use std::sync::Mutex;
use wgpu::util::DeviceExt;

/// Uniform block (matches `Params` in kernel.wgsl).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct Params {
    pub nrays: u32,
    pub mode: u32,
    pub ab: i32,
    pub ad: i32,
    pub lr: i32,
    pub lw: f32,
    pub dt: f32,
    pub ds: f32,
    pub dj: f32,
    pub st: f32,
    pub ss: f32,
    pub flags: u32,
    pub av: [f32; 3],
    pub eps: f32,
    pub cube_size: f32,
    pub nsrc: u32,
    /// Render: 0 for the first dispatch of a batch, else resumed.
    pub pass: u32,
    /// Render: loop iterations per thread and dispatch (see [`KernelOpts::budget`]).
    pub budget: u32,
    /// Render: threads per primary ray (see [`GpuBackend::split_for`]).
    pub split: u32,
    /// Render: `defer` level (`u32::MAX` none), query capacity, `-dc` (f32 bits).
    pub pad: [u32; 3],
    /// Bench: rays traced per thread (see [`GpuIntersector::bench`]).
    pub bench_n: u32,
    /// Bench: 0 primary (jittered), 1 diffuse.
    pub bench_mode: u32,
    /// Bench, primary mode: direction jitter (0: the input ray itself).
    pub bench_jitter: f32,
    pub pad3: u32,
}

/// One input ray (matches `RayIn`).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct RayIn {
    pub org: [f32; 3],
    pub rmax: f32,
    pub dir: [f32; 3],
    pub valid: u32,
    pub rng: [u32; 4],
}

/// A deferred ambient evaluation (matches `Query` in kernel.wgsl; positions relative to the scene centre).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct Query {
    pub pos: [f32; 3], pub ray: u32,
    pub ron: [f32; 3], pub weight: f32,
    pub nrm: [f32; 3], pub rlvl: i32,
    pub coef: [f32; 3], pub crtype: u32,
    pub cext: [f32; 3], pub skip: u32,
    pub skip_inst: u32, pub pad: [u32; 3],
}

/// A record sample ray's state (matches `SampIn`).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct SampIn {
    pub cext: [f32; 3], pub weight: f32,
    pub rtype: u32, pub crtype: u32, pub rlvl: i32, pub level: i32,
    pub skip: u32, pub skip_inst: u32, pub pad: [u32; 2],
}

/// One result (matches `RayOut`).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct RayOut {
    pub value: [f32; 3],
    pub dist: f32,
    pub point: [f32; 3],
    pub failed: u32,
    pub normal: [f32; 3],
    pub obj: u32,
    pub modifier: u32,
    pub surf: u32,
    pub inst: u32,
    /// Effective distance (Radiance's `raydistance`) of render rays; the first hit's otherwise.
    pub deff: f32,
}

/// Size of the kernel's `ThreadState` (storage layout): 48 bytes, then the distance nodes
/// (`DMAX` of 16 bytes, kernel.wgsl `dn_open`).
const THREAD_STATE_BYTES: u64 = 48 + 16 * 8;

/// Loop iterations per thread and dispatch on software adapters. llvmpipe
/// (lavapipe) ends *every* loop of a shader invocation once 65535 loop
/// iterations have run in it (gallivm's `LP_MAX_TGSI_LOOP_ITERATIONS`, shared by
/// all loops, per SIMD group of 8 threads), silently; a megakernel path tree is
/// far longer than that, so the render kernel stops after this many iterations
/// (every loop in the kernel counts), saves its state and is dispatched again.
/// 8 lanes x 6000 stays below 65535 even if the lanes never overlapped.
pub const SOFTWARE_BUDGET: u32 = 6000;

/// Parameters of the cache lookup kernel (amblook.wgsl `LookParams`).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
struct LookParams { n: u32, nnodes: u32, aa: f32, minarad: f32, cube_org: [f32; 3], cube_size: f32 }

/// One cache lookup (amblook.wgsl `LookIn`): point (relative to the scene centre), weight, surface normal, level, shading normal.
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct LookIn {
    pub pos: [f32; 3], pub weight: f32, pub ron: [f32; 3], pub level: i32, pub nrm: [f32; 3],
    /// The surface the query lies on if planar, and its instance (the leak test's first ray skips it).
    pub skip: u32, pub skip_inst: u32,
    /// Only records whose `seq` is at most this (`AmbRecord::seq`; u32::MAX: all).
    pub seqlim: u32, pub pad: [u32; 2],
}

/// A lookup's result: weighted sum of record values, sum of weights, and 1 if the host must look it up (an octree too deep).
#[derive(Clone, Copy, Debug, Pod, Zeroable, Default)]
#[repr(C)]
pub struct LookOut { pub acol: [f32; 3], pub wsum: f32, pub host: u32, pub leaks: u32, pub pad: [u32; 2] }

/// [`SOFTWARE_BUDGET`] for kernels with generated pattern functions. llvmpipe also
/// counts loops (and switches, which it may turn into loops) that a SIMD group passes
/// with every lane masked off, and `work` does not see those; the pattern code adds
/// such paths to every shading. Measured on room_jugs (gensky sky, -ab 3 -ad 64,
/// 392 rays): 16 rays cut short (code 7) at 6000, none at 3000. Also used with virtual
/// sources (each relayed source adds shadow chains through mirrors to every shading):
/// tests/clipmirror.rs at -ab 2, 880 rays: 5 cut short at 6000, none at 3000.
/// Sixth session (one rayshade call site, cached variables evaluated in place):
/// rt_inst's mc test (tmesh.cal textures, 480 rays) had 9 cut short at 3000, none at 2000.
pub const SOFTWARE_BUDGET_CALPAT: u32 = 2000;

/// Device buffers and pipelines for one scene.
struct Engine {
    ctx: GpuContext,
    pk: Packed,
    nodes: wgpu::Buffer,
    data: wgpu::Buffer,
    layout: wgpu::BindGroupLayout,
    cast: wgpu::ComputePipeline,
    render: Option<wgpu::ComputePipeline>,
    /// Kernel options the module was generated with.
    opts: KernelOpts,
    pipeline_layout: wgpu::PipelineLayout,
    /// The traversal benchmark kernel (`bench_main`), compiled on first use.
    bench: std::sync::OnceLock<wgpu::ComputePipeline>,
    /// The irradiance cache lookup kernel (amblook.wgsl), built when first used.
    amblook: std::sync::OnceLock<Result<AmbLook, GpuError>>,
    workgroup: u32,
    batch: usize,
    /// Per-thread ray-tree stack storage (render kernel).
    stack: wgpu::Buffer,
    /// Per-thread state between resumed dispatches (render kernel).
    tstate: wgpu::Buffer,
    /// Count of threads not finished after a dispatch, and its read-back copy.
    pending: wgpu::Buffer,
    pending_rb: wgpu::Buffer,
    /// Loop iterations per thread and dispatch.
    budget: u32,
    /// Dispatches of the last render batch (diagnostics).
    last_passes: std::sync::atomic::AtomicU32,
    /// Serialises dispatches (the Backend trait is `Sync`).
    lock: Mutex<()>,
    /// `CANDELA_GPU_TIMING`: dispatch and lookup timings on stderr (diagnostics).
    timing: bool,
    /// Source statistics' bindings for the kernels that keep none (cast, bench, lookups).
    nostats: SrcStats,
    /// Replay values' binding (`RVAL`) when a dispatch has none.
    rval_none: wgpu::Buffer,
}

/// A run's per-source shadow-test statistics on the device, for `-dt` (kernel.wgsl
/// `direct`): (hits, tests) per source (`SSTAT`), and their copy at each dispatch's start
/// (`SSNAP`). Each [`GpuBackend`] keeps its own, as each Radiance process does.
struct SrcStats {
    stat: wgpu::Buffer,
    snap: wgpu::Buffer,
}

impl SrcStats {
    /// Statistics for `nsrc` sources, each starting at (1, 2) as Radiance's do.
    fn new(ctx: &GpuContext, nsrc: u32) -> SrcStats {
        let n = nsrc.max(1) as usize;
        let w: Vec<u32> = (0..n).flat_map(|_| [1u32, 2u32]).collect();
        let dev = &ctx.device;
        let stat = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("source stats"), contents: bytemuck::cast_slice(&w), usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC });
        let snap = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("source stats snapshot"), size: stat.size(), usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        SrcStats { stat, snap }
    }
}

/// The cache lookup kernel ([`Engine::amb_lookup`]): pipeline, its bind group 1 layout, and
/// the per-ray buffers of bind group 0, which the lookup does not use but the layout needs.
struct AmbLook {
    pipe: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    unused: [wgpu::Buffer; 4],
}

fn storage(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only }, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

impl Engine {
    fn new(ctx: GpuContext, pk: Packed, opts: KernelOpts) -> Result<Engine, GpuError> {
        let dev = &ctx.device;
        let lim = dev.limits();
        let nbytes = (pk.data.len() * 4).max(pk.nodes.len() * 16) as u64;
        if nbytes > lim.max_storage_buffer_binding_size || nbytes > lim.max_buffer_size {
            return Err(GpuError::Unsupported(format!("scene needs a {nbytes}-byte buffer, device allows {}", lim.max_storage_buffer_binding_size)));
        }
        let t_gen = std::time::Instant::now();
        let src = generate(&pk, &opts);
        if let Ok(p) = std::env::var("CANDELA_GPU_DUMP") { let _ = std::fs::write(p, &src); }
        let src_lines = src.lines().count();
        let t_compile = std::time::Instant::now();
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("candela"), source: wgpu::ShaderSource::Wgsl(src.into()) });
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("candela"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                    count: None,
                },
                storage(1, true), storage(2, true), storage(3, true), storage(4, false), storage(5, false),
                storage(6, false), storage(7, false), storage(8, false), storage(9, true),
                storage(10, false), storage(11, true), storage(12, true),
            ],
        });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("candela"), bind_group_layouts: &[Some(&layout)], immediate_size: 0 });
        let mk = |entry: &str| dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry), layout: Some(&pl), module: &module, entry_point: Some(entry),
            compilation_options: Default::default(), cache: None,
        });
        let cast = mk("cast_main");
        let render = if opts.render { Some(mk("render_main")) } else { None };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader(e.to_string()));
        }
        if std::env::var_os("CANDELA_VERBOSE").is_some() {
            // kernel build cost: WGSL generation, then naga + the driver's compile (pipeline creation)
            eprintln!("candela: GPU kernel: {src_lines} lines of WGSL generated in {:.3} s, compiled in {:.2} s ({})",
                t_compile.duration_since(t_gen).as_secs_f64(), t_compile.elapsed().as_secs_f64(), ctx.info.name);
        }
        let nodes = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("nodes"), contents: bytemuck::cast_slice(&pk.nodes), usage: wgpu::BufferUsages::STORAGE });
        let data = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("data"), contents: bytemuck::cast_slice(&pk.data), usage: wgpu::BufferUsages::STORAGE });
        let item = 176u64; // size of `Item` in storage layout
        // threads per dispatch: enough to fill a large GPU (an H100 holds ~270k threads)
        let soft = crate::device::is_software(&ctx.info);
        let mut batch: usize = std::env::var("CANDELA_GPU_BATCH").ok().and_then(|s| s.parse().ok()).unwrap_or(if soft { 1 << 14 } else { 1 << 17 });
        let maxb = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size) / (item * opts.stack as u64);
        batch = batch.min(maxb as usize).max(1);
        let ssize = if opts.render { item * opts.stack as u64 * batch as u64 } else { 16 };
        let stack = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("stack"), size: ssize, usage: wgpu::BufferUsages::STORAGE, mapped_at_creation: false });
        let tsize = if opts.render { THREAD_STATE_BYTES * batch as u64 } else { THREAD_STATE_BYTES };
        let tstate = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("tstate"), size: tsize, usage: wgpu::BufferUsages::STORAGE, mapped_at_creation: false });
        let pending = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("pending"), size: 16, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let pending_rb = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("pending_rb"), size: 16, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let budget = opts.budget.or_else(|| std::env::var("CANDELA_GPU_BUDGET").ok().and_then(|v| v.parse().ok())).unwrap_or(if !crate::device::is_software(&ctx.info) { u32::MAX } else if (pk.feat.calpat || pk.feat.virt) && opts.render { SOFTWARE_BUDGET_CALPAT } else { SOFTWARE_BUDGET });
        let nostats = SrcStats::new(&ctx, 1);
        let rval_none = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("no replay"), size: 16, usage: wgpu::BufferUsages::STORAGE, mapped_at_creation: false });
        let eng = Engine { ctx, pk, nodes, data, layout, cast, render, opts, pipeline_layout: pl, bench: Default::default(), amblook: Default::default(), workgroup: opts.workgroup, batch, stack, tstate, pending, pending_rb, budget,
            last_passes: Default::default(), lock: Mutex::new(()), timing: std::env::var_os("CANDELA_GPU_TIMING").is_some(), nostats, rval_none };
        Ok(eng)
    }

    /// Run `entry` over `rays`, in batches.
    fn dispatch(&self, render: bool, params: Params, rays: &[RayIn], stats: &SrcStats) -> Result<Vec<RayOut>, GpuError> {
        Ok(self.dispatch_q(render, params, rays, None, 0, None, stats)?.0)
    }

    /// [`Engine::dispatch`] with record sample rays `samp` (mode 3, one per ray)
    /// and up to `qper` deferred ambient queries per ray (`Params::defer`);
    /// the queries' `ray` indexes `rays`. With `replay` (per ray, the values of its
    /// ambient evaluations at `Params::defer` in the order its first trace noted them)
    /// the kernel takes those values instead of noting queries (flag bit 4).
    fn dispatch_q(&self, render: bool, params: Params, rays: &[RayIn], samp: Option<&[SampIn]>, qper: u32, replay: Option<&[Vec<[f32; 3]>]>, stats: &SrcStats) -> Result<(Vec<RayOut>, Vec<Query>), GpuError> {
        let _g = self.lock.lock().map_err(|_| GpuError::Runtime("lock poisoned".into()))?;
        let dev = &self.ctx.device;
        let pipe = if render { self.render.as_ref().ok_or_else(|| GpuError::Runtime("no render kernel".into()))? } else { &self.cast };
        let mut out = Vec::with_capacity(rays.len());
        let mut queries = Vec::new();
        let bsz = self.batch.max(1);
        // buffers sized for the largest chunk, allocated once per call and reused by every chunk
        let most = rays.len().min(bsz).max(1);
        let qcap_most = (qper as usize * most).max(1);
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let sbuf = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("samples"), size: (if samp.is_some() { most } else { 1 } * std::mem::size_of::<SampIn>()) as u64, usage: storage, mapped_at_creation: false });
        let qbuf = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("queries"), size: (qcap_most * std::mem::size_of::<Query>()) as u64, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let rb = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("rays"), size: (most * std::mem::size_of::<RayIn>()) as u64, usage: storage, mapped_at_creation: false });
        let ob = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("out"), size: (most * std::mem::size_of::<RayOut>()) as u64, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let timing = self.timing;
        let t_start = std::time::Instant::now();
        let (mut t_kernel, mut t_back) = (0.0f64, 0.0f64);
        for (ci, chunk) in rays.chunks(bsz).enumerate() {
            let mut p = params;
            p.nrays = chunk.len() as u32;
            let qcap = (qper as usize * chunk.len()).max(1);
            p.pad[1] = if qper > 0 { qcap as u32 } else { 0 };
            if let Some(v) = samp { self.ctx.queue.write_buffer(&sbuf, 0, bytemuck::cast_slice(&v[ci * bsz..ci * bsz + chunk.len()])); }
            self.ctx.queue.write_buffer(&rb, 0, bytemuck::cast_slice(chunk));
            let osize = (chunk.len() * std::mem::size_of::<RayOut>()) as u64;
            let groups = (chunk.len() as u32).div_ceil(self.workgroup);
            let maxg = dev.limits().max_compute_workgroups_per_dimension.max(1);
            let (gx, gy) = (groups.min(maxg), groups.div_ceil(maxg).max(1));
            let mut pass_no = 0u32;
            let t_k = std::time::Instant::now();
            // one params buffer and bind group per chunk; each dispatch rewrites the pass number
            let ub = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("params"), size: std::mem::size_of::<Params>() as u64, usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
            // replay values of the chunk: per ray (offset, count), then the values
            let rv = replay.map(|all| {
                let per = &all[ci * bsz..ci * bsz + chunk.len()];
                let mut words: Vec<[f32; 4]> = Vec::with_capacity(chunk.len() + per.iter().map(|v| v.len()).sum::<usize>());
                let mut off = 0u32;
                for v in per { words.push([f32::from_bits(off), f32::from_bits(v.len() as u32), 0.0, 0.0]); off += v.len() as u32; }
                for v in per { for a in v { words.push([a[0], a[1], a[2], 0.0]); } }
                dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("replay"), contents: bytemuck::cast_slice(&words), usage: wgpu::BufferUsages::STORAGE })
            });
            if replay.is_some() { p.flags |= 16; }
            let bg = self.bind_main("candela", &ub, &rb, &ob, &qbuf, &sbuf, rv.as_ref(), stats);
            loop {
                // render: dispatch until no thread is pending (each dispatch spends at most `budget` per thread)
                let mut pp = p;
                pp.pass = pass_no;
                pp.budget = self.budget;
                self.ctx.queue.write_buffer(&ub, 0, bytemuck::bytes_of(&pp));
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("candela") });
                // word 0: threads pending after this dispatch; word 1: queries of the chunk
                enc.clear_buffer(&self.pending, 0, if pass_no == 0 { None } else { Some(4) });
                // the run's source statistics as this dispatch starts (`SSNAP`)
                enc.copy_buffer_to_buffer(&stats.stat, 0, &stats.snap, 0, stats.stat.size());
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("candela"), timestamp_writes: None });
                    pass.set_pipeline(pipe);
                    pass.set_bind_group(0, &bg, &[]);
                    pass.dispatch_workgroups(gx, gy, 1);
                }
                if !render {
                    self.ctx.queue.submit([enc.finish()]);
                    break;
                }
                enc.copy_buffer_to_buffer(&self.pending, 0, &self.pending_rb, 0, 16);
                self.ctx.queue.submit([enc.finish()]);
                let left = self.read_u32(&self.pending_rb)?;
                pass_no += 1;
                if left == 0 { break; }
                if pass_no > 1 << 20 { return Err(GpuError::Runtime(format!("{left} rays still pending after {pass_no} dispatches"))); }
            }
            if render { self.last_passes.store(pass_no, std::sync::atomic::Ordering::Relaxed); }
            if timing { t_kernel += t_k.elapsed().as_secs_f64(); }
            let t_b = std::time::Instant::now();
            if qper > 0 {
                let nq = (self.read_words(&self.pending_rb)?[1] as usize).min(qcap);
                if nq > 0 {
                    let bytes = self.copy_back(&qbuf, (nq * std::mem::size_of::<Query>()) as u64)?;
                    let base = (ci * bsz) as u32;
                    queries.extend(bytemuck::cast_slice::<u8, Query>(&bytes).iter().map(|q| Query { ray: q.ray + base, ..*q }));
                }
            }
            out.extend_from_slice(bytemuck::cast_slice::<u8, RayOut>(&self.copy_back(&ob, osize)?));
            if timing { t_back += t_b.elapsed().as_secs_f64(); }
        }
        if timing {
            eprintln!("gpu dispatch: mode {}, {} rays in {} chunks, {} queries: total {:.4} s, kernel {:.4} s, read-back {:.4} s",
                params.mode, rays.len(), rays.len().div_ceil(bsz), queries.len(), t_start.elapsed().as_secs_f64(), t_kernel, t_back);
        }
        Ok((out, queries))
    }

    /// The main kernels' bind group: params, scene buffers, rays `rb`, results
    /// `ob`, the per-thread stack and state, the pending counter, queries `qb`
    /// and sample inputs `sb`.
    fn bind_main(&self, label: &str, ub: &wgpu::Buffer, rb: &wgpu::Buffer, ob: &wgpu::Buffer, qb: &wgpu::Buffer, sb: &wgpu::Buffer, rv: Option<&wgpu::Buffer>, stats: &SrcStats) -> wgpu::BindGroup {
        let bufs = [ub, &self.nodes, &self.data, rb, ob, &self.stack, &self.tstate, &self.pending, qb, sb, &stats.stat, &stats.snap, rv.unwrap_or(&self.rval_none)];
        let entries: Vec<wgpu::BindGroupEntry> = bufs.iter().enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() }).collect();
        self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout: &self.layout, entries: &entries })
    }

    /// Map a 16-byte read-back buffer and return its four words.
    fn read_words(&self, b: &wgpu::Buffer) -> Result<[u32; 4], GpuError> {
        let v = self.read_back(b)?;
        let w = bytemuck::cast_slice::<u8, u32>(&v);
        Ok([w[0], w[1], w[2], w[3]])
    }

    /// Map a 16-byte read-back buffer and return its first word.
    fn read_u32(&self, b: &wgpu::Buffer) -> Result<u32, GpuError> { Ok(self.read_words(b)?[0]) }

    /// Copy the first `bytes` of device buffer `src` to the host.
    fn copy_back(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>, GpuError> {
        let dev = &self.ctx.device;
        let sb = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("staging"), size: bytes, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("candela") });
        enc.copy_buffer_to_buffer(src, 0, &sb, 0, bytes);
        self.ctx.queue.submit([enc.finish()]);
        self.read_back(&sb)
    }

    /// Irradiance cache lookups on the device (amblook.wgsl, the twin of `sumambient`).
    fn amb_lookup(&self, params: &Params, flat: &candela_render::ambient::AmbFlat, aa: f64, minarad: f64, q: &[LookIn]) -> Result<Vec<LookOut>, GpuError> {
        if q.is_empty() { return Ok(Vec::new()); }
        let dev = &self.ctx.device;
        let built = self.amblook.get_or_init(|| {
            let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
            // the cast-only kernel (traversal for the leak tests) with the lookup appended
            let src = generate(&self.pk, &KernelOpts { render: false, bench: false, amblook: true, ..self.opts });
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("amblook"), source: wgpu::ShaderSource::Wgsl(src.into()) });
            let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("amblook"),
                entries: &[
                    wgpu::BindGroupLayoutEntry { binding: 0, visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None }, count: None },
                    storage(1, true), storage(2, true), storage(3, true), storage(4, true), storage(5, false),
                ],
            });
            let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("amblook"), bind_group_layouts: &[Some(&self.layout), Some(&layout)], immediate_size: 0 });
            let pipe = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("amb_lookup_main"), layout: Some(&pl), module: &module, entry_point: Some("amb_lookup_main"),
                compilation_options: Default::default(), cache: None,
            });
            let unused = ["look rays", "look out", "look queries", "look samples"].map(|label| dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label), size: 4096, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false }));
            match pollster::block_on(scope.pop()) { Some(e) => Err(GpuError::Shader(e.to_string())), None => Ok(AmbLook { pipe, layout, unused }) }
        });
        let AmbLook { pipe, layout, unused } = built.as_ref().map_err(|e| e.clone())?;
        let _g = self.lock.lock().map_err(|_| GpuError::Runtime("lock poisoned".into()))?;
        let init = |label, bytes: &[u8], usage| dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage });
        let st = wgpu::BufferUsages::STORAGE;
        // empty arrays still need a binding
        let nodes: &[[u32; 4]] = if flat.nodes.is_empty() { &[[u32::MAX, 0, 0, 0]] } else { &flat.nodes };
        let keys: &[u32] = if flat.keys.is_empty() { &[0] } else { &flat.keys };
        let recs: &[f32] = if flat.recs.is_empty() { &[0.0; candela_render::ambient::AmbFlat::REC_WORDS] } else { &flat.recs };
        // group 0: the kernel's own (its params for the traversal's epsilon, the scene
        // buffers; the per-ray buffers are not used by the lookup)
        let pub_ = init("look kernel params", bytemuck::bytes_of(params), wgpu::BufferUsages::UNIFORM);
        let bg0 = self.bind_main("amblook kernel", &pub_, &unused[0], &unused[1], &unused[2], &unused[3], None, &self.nostats);
        let nb = init("amb nodes", bytemuck::cast_slice(nodes), st);
        let kb = init("amb keys", bytemuck::cast_slice(keys), st);
        let rb = init("amb records", bytemuck::cast_slice(recs), st);
        let mut out = Vec::with_capacity(q.len());
        let chunk = (self.batch.max(1) * 8).min(1 << 20);
        let maxg = dev.limits().max_compute_workgroups_per_dimension.max(1);
        for part in q.chunks(chunk) {
            let lp = LookParams { n: part.len() as u32, nnodes: flat.nodes.len() as u32, aa: aa as f32, minarad: minarad as f32, cube_org: flat.cube_org, cube_size: flat.cube_size };
            let ub = init("look params", bytemuck::bytes_of(&lp), wgpu::BufferUsages::UNIFORM);
            let ib = init("lookups", bytemuck::cast_slice(part), st);
            let osize = (part.len() * std::mem::size_of::<LookOut>()) as u64;
            let ob = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("lookup out"), size: osize, usage: st | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
            let bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("amblook"), layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: ub.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: nb.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: kb.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: rb.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 4, resource: ib.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 5, resource: ob.as_entire_binding() },
                ],
            });
            let groups = (part.len() as u32).div_ceil(64);
            let (gx, gy) = (groups.min(maxg), groups.div_ceil(maxg).max(1));
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("amblook") });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("amblook"), timestamp_writes: None });
                pass.set_pipeline(pipe);
                pass.set_bind_group(0, &bg0, &[]);
                pass.set_bind_group(1, &bg, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
            self.ctx.queue.submit([enc.finish()]);
            out.extend_from_slice(bytemuck::cast_slice::<u8, LookOut>(&self.copy_back(&ob, osize)?));
        }
        Ok(out)
    }

    fn ray_in(&self, r: &PrimaryRay, seed: u64) -> RayIn {
        let c = self.pk.centre;
        let o = r.org - c;
        RayIn {
            org: o.as_vec3().to_array(),
            rmax: r.rmax as f32,
            dir: r.dir.as_vec3().to_array(),
            valid: (r.dir != DVec3::ZERO) as u32,
            rng: Pcg32::for_ray(seed, r.index).words(),
        }
    }

    fn eps(&self) -> f32 { (self.pk.size * 1e-6).max(1e-7) as f32 }
}

/// Nearest-hit queries on the GPU (the `cast` kernel).
pub struct GpuIntersector {
    eng: std::sync::Arc<Engine>,
}

/// One GPU hit, in world coordinates.
#[derive(Clone, Copy, Debug)]
pub struct GpuHit {
    pub t: f64,
    pub obj: u32,
    pub modifier: u32,
    pub normal: DVec3,
    pub failed: bool,
}

impl GpuIntersector {
    /// Upload `world`'s geometry.
    pub fn new(world: &World, policy: AdapterPolicy) -> Result<GpuIntersector, GpuError> {
        let ctx = GpuContext::open(policy)?;
        let pk = pack_geometry(world)?;
        let eng = Engine::new(ctx, pk, KernelOpts { render: false, ..Default::default() })?;
        Ok(GpuIntersector { eng: std::sync::Arc::new(eng) })
    }
    /// Device description.
    pub fn describe(&self) -> String { self.eng.ctx.describe() }
    /// Nearest hit of each ray (`None` = no hit).
    pub fn intersect(&self, rays: &[PrimaryRay]) -> Result<Vec<Option<GpuHit>>, GpuError> { self.eng.intersect(rays) }
}

impl Engine {
    fn intersect(&self, rays: &[PrimaryRay]) -> Result<Vec<Option<GpuHit>>, GpuError> {
        let ins: Vec<RayIn> = rays.iter().map(|r| self.ray_in(r, 0)).collect();
        let p = Params { eps: self.eps(), cube_size: self.pk.size as f32, ..Default::default() };
        let outs = self.dispatch(false, p, &ins, &self.nostats)?;
        Ok(outs.iter().map(|o| {
            if o.surf == u32::MAX && o.failed == 0 { None } else {
                Some(GpuHit { t: o.dist as f64, obj: o.obj, modifier: o.modifier, normal: glam::Vec3::from_array(o.normal).as_dvec3(), failed: o.failed != 0 })
            }
        }).collect())
    }
}

/// What the traversal benchmark traces (see [`GpuIntersector::bench`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BenchMode {
    /// Each thread traces its primary ray again and again, the direction
    /// offset by a random amount of up to ±`jitter`/2 along two perpendicular
    /// axes (about a pixel's angle keeps successive rays coherent); with
    /// `jitter` 0 every ray is the input ray itself, bounded by its `rmax`.
    Primary { jitter: f32 },
    /// From each primary ray's hit point (found first with the `cast` kernel,
    /// not timed; rays that miss are dropped), cosine-distributed directions
    /// about the hit normal (on the side the ray came from), unbounded.
    Diffuse,
}

/// Result of [`GpuIntersector::bench`].
#[derive(Clone, Debug)]
pub struct BenchResult {
    /// Threads dispatched (input rays; diffuse: primary rays that hit).
    pub threads: usize,
    /// Rays traced in one dispatch (threads with a valid ray x per-thread count).
    pub rays: u64,
    /// Rays that hit a surface.
    pub hits: u64,
    /// Sum of the hit distances (a checksum).
    pub tsum: f64,
    /// Threads whose traversal failed (BVH stack overflow).
    pub failed: u64,
    /// GPU seconds of one dispatch: median over the repetitions.
    pub gpu_s: f64,
    /// The fastest repetition.
    pub gpu_s_min: f64,
    /// Wall-clock seconds of one dispatch (submit + wait), the empty-dispatch
    /// time subtracted: median over the repetitions.
    pub wall_s: f64,
    /// The empty-dispatch (one workgroup, no rays) wall-clock time subtracted.
    pub baseline_s: f64,
    /// Timed dispatches (fewer than asked for once 10 s have passed).
    pub reps: u32,
    /// "timestamp" (GPU timestamp queries) or "wall-clock" (no timestamp support: `gpu_s` = `wall_s`).
    pub timer: &'static str,
}

impl BenchResult {
    /// Rays per second (from `gpu_s`).
    pub fn rays_per_s(&self) -> f64 { self.rays as f64 / self.gpu_s }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { return f64::NAN; }
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

impl GpuIntersector {
    /// Traversal throughput: see [`BenchMode`]. Uploads the rays once, then
    /// dispatches `bench_main` `reps` times (each thread traces `per_thread`
    /// rays and writes one record), waiting for each; reports the GPU time of
    /// one dispatch from timestamp queries where the device has them, else
    /// wall-clock minus an empty dispatch. The first
    /// (untimed) dispatches include the kernel compile on lavapipe.
    pub fn bench(&self, rays: &[PrimaryRay], mode: BenchMode, per_thread: u32, reps: u32) -> Result<BenchResult, GpuError> {
        self.eng.bench(rays, mode, per_thread, reps.max(1))
    }
    /// True on a software adapter (lavapipe).
    pub fn is_software(&self) -> bool { crate::device::is_software(&self.eng.ctx.info) }
}

impl Engine {
    fn bench_pipeline(&self) -> Result<&wgpu::ComputePipeline, GpuError> {
        if let Some(p) = self.bench.get() { return Ok(p); }
        let dev = &self.ctx.device;
        let opts = KernelOpts { render: false, bench: true, ..self.opts };
        let src = generate(&self.pk, &opts);
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("candela-bench"), source: wgpu::ShaderSource::Wgsl(src.into()) });
        let pipe = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("bench_main"), layout: Some(&self.pipeline_layout), module: &module, entry_point: Some("bench_main"),
            compilation_options: Default::default(), cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) { return Err(GpuError::Shader(e.to_string())); }
        Ok(self.bench.get_or_init(|| pipe))
    }

    /// Map a read-back buffer and copy its contents.
    fn read_back(&self, b: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        let (tx, rx) = std::sync::mpsc::channel();
        b.slice(..).map_async(wgpu::MapMode::Read, move |r| { let _ = tx.send(r); });
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Runtime(e.to_string()))?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::Runtime(e.to_string())),
            Err(e) => return Err(GpuError::Runtime(e.to_string())),
        }
        let v = b.slice(..).get_mapped_range().map_err(|e| GpuError::Runtime(e.to_string()))?.to_vec();
        b.unmap();
        Ok(v)
    }

    fn bench(&self, rays: &[PrimaryRay], mode: BenchMode, per_thread: u32, reps: u32) -> Result<BenchResult, GpuError> {
        let pipe = self.bench_pipeline()?;
        // inputs: primary rays, or the hit points of a cast pass
        let ins: Vec<RayIn> = match mode {
            BenchMode::Primary { .. } => rays.iter().map(|r| self.ray_in(r, 1)).collect(),
            BenchMode::Diffuse => {
                let prim: Vec<RayIn> = rays.iter().map(|r| self.ray_in(r, 0)).collect();
                let p = Params { eps: self.eps(), cube_size: self.pk.size as f32, ..Default::default() };
                let outs = self.dispatch(false, p, &prim, &self.nostats)?;
                outs.iter().zip(rays).zip(&prim).filter(|((o, _), ri)| ri.valid != 0 && o.surf != u32::MAX && o.failed == 0)
                    .map(|((o, r), ri)| {
                        let n = glam::Vec3::from_array(o.normal);
                        let n = if n.dot(glam::Vec3::from_array(ri.dir)) > 0.0 { -n } else { n };
                        let w = Pcg32::for_ray(2, r.index).words();
                        RayIn { org: o.point, rmax: 0.0, dir: n.to_array(), valid: 1, rng: [w[0], w[1], o.surf, o.inst] }
                    }).collect()
            }
        };
        let _g = self.lock.lock().map_err(|_| GpuError::Runtime("lock poisoned".into()))?;
        let dev = &self.ctx.device;
        let lim = dev.limits();
        let n = ins.len();
        let osize = (n.max(1) * std::mem::size_of::<RayOut>()) as u64;
        let maxb = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
        if osize > maxb {
            return Err(GpuError::Unsupported(format!("{n} bench threads need a {osize}-byte buffer, device allows {maxb}")));
        }
        let (jitter, bmode) = match mode { BenchMode::Primary { jitter } => (jitter, 0), BenchMode::Diffuse => (0.0, 1) };
        let params = Params { nrays: n as u32, eps: self.eps(), cube_size: self.pk.size as f32, bench_n: per_thread, bench_mode: bmode, bench_jitter: jitter, ..Default::default() };
        let empty = Params { nrays: 0, ..params };
        let mkbuf = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage });
        let dummy = [RayIn::default()];
        let rb = mkbuf("bench rays", bytemuck::cast_slice(if ins.is_empty() { &dummy[..] } else { &ins[..] }), wgpu::BufferUsages::STORAGE);
        let ob = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("bench out"), size: osize, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let sb = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("bench staging"), size: osize, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let qdummy = mkbuf("bench queries", bytemuck::bytes_of(&Query::default()), wgpu::BufferUsages::STORAGE);
        let sdummy = mkbuf("bench samples", bytemuck::bytes_of(&SampIn::default()), wgpu::BufferUsages::STORAGE);
        let bind = |ub: &wgpu::Buffer| self.bind_main("bench", ub, &rb, &ob, &qdummy, &sdummy, None, &self.nostats);
        let ub = mkbuf("bench params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let ube = mkbuf("bench params (empty)", bytemuck::bytes_of(&empty), wgpu::BufferUsages::UNIFORM);
        let warm = Params { nrays: (n as u32).min(1024), ..params };
        let ubw = mkbuf("bench params (warm-up)", bytemuck::bytes_of(&warm), wgpu::BufferUsages::UNIFORM);
        let (bg, bge, bgw) = (bind(&ub), bind(&ube), bind(&ubw));
        // timestamps where the device has them
        let ts = dev.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let qs = ts.then(|| dev.create_query_set(&wgpu::QuerySetDescriptor { label: Some("bench"), ty: wgpu::QueryType::Timestamp, count: 2 }));
        let qres = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("bench ts"), size: 16, usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
        let qrb = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("bench ts rb"), size: 16, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
        let period = self.ctx.queue.get_timestamp_period() as f64 * 1e-9;
        let groups = (n as u32).div_ceil(self.workgroup).max(1);
        let maxg = lim.max_compute_workgroups_per_dimension.max(1);
        let (gx, gy) = if groups <= maxg { (groups, 1) } else { (maxg, groups.div_ceil(maxg)) };
        // one dispatch, waited for: (wall seconds, GPU seconds from the timestamps)
        let run = |bg: &wgpu::BindGroup, gx: u32, gy: u32, stamp: bool| -> Result<(f64, Option<f64>), GpuError> {
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bench") });
            {
                let tw = qs.as_ref().filter(|_| stamp).map(|q| wgpu::ComputePassTimestampWrites { query_set: q, beginning_of_pass_write_index: Some(0), end_of_pass_write_index: Some(1) });
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("bench"), timestamp_writes: tw });
                pass.set_pipeline(pipe);
                pass.set_bind_group(0, bg, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
            let stamped = stamp && qs.is_some();
            if let (true, Some(q)) = (stamped, qs.as_ref()) {
                enc.resolve_query_set(q, 0..2, &qres, 0);
                enc.copy_buffer_to_buffer(&qres, 0, &qrb, 0, 16);
            }
            let cb = enc.finish();
            let t0 = std::time::Instant::now();
            self.ctx.queue.submit([cb]);
            dev.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Runtime(e.to_string()))?;
            let wall = t0.elapsed().as_secs_f64();
            let gpu = if stamped {
                let v = self.read_back(&qrb)?;
                let t: &[u64] = bytemuck::cast_slice(&v);
                Some(t[1].wrapping_sub(t[0]) as f64 * period)
            } else { None };
            Ok((wall, gpu))
        };
        // warm-up (untimed): the first dispatches compile the kernel and are slow on lavapipe
        run(&bge, 1, 1, false)?;
        run(&bgw, warm.nrays.div_ceil(self.workgroup).max(1), 1, false)?;
        // empty dispatches: the submit + wait overhead
        let mut base: Vec<f64> = (0..5).map(|_| run(&bge, 1, 1, false).map(|r| r.0)).collect::<Result<_, _>>()?;
        let baseline = median(&mut base);
        let (mut walls, mut gpus) = (Vec::new(), Vec::new());
        let t_all = std::time::Instant::now();
        for _ in 0..reps {
            let (w, g) = run(&bg, gx, gy, true)?;
            walls.push((w - baseline).max(0.0));
            if let Some(g) = g { gpus.push(g); }
            // keep a slow device's run short: no new repetition after 10 s
            if t_all.elapsed().as_secs_f64() > 10.0 { break; }
        }
        let reps = walls.len() as u32;
        // results (identical for every repetition)
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bench") });
        enc.copy_buffer_to_buffer(&ob, 0, &sb, 0, osize);
        self.ctx.queue.submit([enc.finish()]);
        let v = self.read_back(&sb)?;
        let outs: &[RayOut] = bytemuck::cast_slice(&v);
        let (mut hits, mut tsum, mut done, mut failed) = (0u64, 0f64, 0u64, 0u64);
        for o in &outs[..n] {
            hits += o.obj as u64;
            tsum += o.dist as f64;
            done += o.surf as u64;
            failed += (o.failed != 0) as u64;
        }
        let valid = ins.iter().filter(|r| r.valid & 1 != 0).count() as u64 * per_thread as u64;
        if done != valid {
            return Err(GpuError::Runtime(format!("bench: {done} of {valid} rays traced (the driver's loop limiter? use fewer rays per thread)")));
        }
        let wall_s = median(&mut walls.clone());
        let min_w = walls.iter().cloned().fold(f64::INFINITY, f64::min);
        let (gpu_s, gpu_s_min, timer) = if gpus.is_empty() { (wall_s, min_w, "wall-clock") } else {
            let m = gpus.iter().cloned().fold(f64::INFINITY, f64::min);
            (median(&mut gpus), m, "timestamp")
        };
        Ok(BenchResult { threads: n, rays: done, hits, tsum, failed, gpu_s, gpu_s_min, wall_s, baseline_s: baseline, reps, timer })
    }
}

/// The GPU path tracer as a [`Backend`].
pub struct GpuBackend {
    eng: std::sync::Arc<Engine>,
    params: Params,
    seed: u64,
    /// Threads per primary ray, if fixed (else [`GpuBackend::split_for`] chooses).
    split: Option<u32>,
    /// `-aa` (the cache runs on the host, see [`GpuBackend::needs_passes`]).
    aa: f64,
    /// Rays marked failed so far.
    pub failures: std::sync::atomic::AtomicU64,
    /// Failed rays by reason (index = the kernel's `FAIL_*` code, see [`FAIL_REASONS`]).
    pub fail_reasons: [std::sync::atomic::AtomicU64; NFAIL],
    /// Irradiance cache lookups on the device (`CANDELA_GPU_LOOKUP=0`: on the host).
    pub gpu_lookup: bool,
    lookup_failed: std::sync::atomic::AtomicBool,
    /// Leak tests the device's lookups cast (diagnostics, [`GpuBackend::leak_tests`]).
    leak_tests: std::sync::atomic::AtomicU64,
    /// This run's source statistics (`-dt`).
    stats: SrcStats,
}

/// Names of the kernel's failure codes (`RayOut.failed`), index = code.
pub const FAIL_REASONS: [&str; NFAIL] = ["ok", "instance BVH stack overflow", "BVH stack overflow", "ray-tree stack overflow",
    "shadow chain > 32 surfaces", "item limit", "non-finite value", "loop limiter or other", "pattern recursion deeper than pack::PAT_RECURSION",
    "a pattern outside the sets its call site was built for (pack.rs pat_value_fn)", "a replay met other ambient evaluations than its first trace"];

/// Failure codes the kernel reports (`FAIL_*` in kernel.wgsl, 0 = ok); a larger code counts as the last.
pub const NFAIL: usize = 11;

impl GpuBackend {
    /// Set up for `rd`'s scene and settings; `Err` says why the GPU cannot do it.
    pub fn new(rd: &Renderer, policy: AdapterPolicy) -> Result<GpuBackend, GpuError> {
        let pk = pack_render(rd)?;
        let ctx = GpuContext::open(policy)?;
        Self::with_context(rd, ctx, pk, KernelOpts::default())
    }

    /// Like [`GpuBackend::new`] with an opened device and kernel options.
    pub fn with_context(rd: &Renderer, ctx: GpuContext, pk: Packed, opts: KernelOpts) -> Result<GpuBackend, GpuError> {
        let eng = std::sync::Arc::new(Engine::new(ctx, pk, opts)?);
        Ok(Self::from_engine(rd, eng))
    }

    /// A backend for the same scene with `rd`'s settings (`-ab`, `-ad`, seed, ...),
    /// sharing this one's device, buffers and compiled kernels. `rd` must hold
    /// the scene this backend was built for (only its parameters are read).
    pub fn with_params(&self, rd: &Renderer) -> GpuBackend { Self::from_engine(rd, self.eng.clone()) }

    /// Nearest hits with the `cast` kernel of this backend (`None` = no hit).
    pub fn intersect(&self, rays: &[PrimaryRay]) -> Result<Vec<Option<GpuHit>>, GpuError> { self.eng.intersect(rays) }

    /// Render dispatches used by the last batch (more than 1: resumed, see [`SOFTWARE_BUDGET`]).
    pub fn last_passes(&self) -> u32 { self.eng.last_passes.load(std::sync::atomic::Ordering::Relaxed) }

    fn from_engine(rd: &Renderer, eng: std::sync::Arc<Engine>) -> GpuBackend {
        let p = &rd.params;
        let params = Params {
            nrays: 0, mode: 0, ab: p.ab, ad: p.ad, lr: p.lr, lw: p.lw as f32, dt: p.dt as f32, ds: p.ds as f32,
            dj: p.dj as f32, st: p.st as f32, ss: p.ss as f32, flags: (p.dv as u32) | ((p.backvis as u32) << 1) | ((p.irradiance as u32) << 2) | ((p.eff_dist as u32) << 3),
            av: [p.av[0] as f32, p.av[1] as f32, p.av[2] as f32], eps: eng.eps(), cube_size: eng.pk.size as f32,
            nsrc: eng.pk.nsrc, pass: 0, budget: 0, split: 1, pad: [u32::MAX, 0, (p.dc as f32).to_bits()], bench_n: 0, bench_mode: 0, bench_jitter: 0.0, pad3: 0,
        };
        let split = std::env::var("CANDELA_GPU_SPLIT").ok().and_then(|v| v.parse().ok());
        // lookups on the device by default on hardware; a software adapter is slower at them than the host
        let gpu_lookup = std::env::var("CANDELA_GPU_LOOKUP").map(|v| v != "0").unwrap_or(!crate::device::is_software(&eng.ctx.info));
        let stats = SrcStats::new(&eng.ctx, eng.pk.nsrc);
        GpuBackend { eng, params, seed: p.seed, aa: p.aa, split, failures: Default::default(), fail_reasons: Default::default(), gpu_lookup, lookup_failed: Default::default(), leak_tests: Default::default(), stats }
    }

    /// The kernel's raw results (diagnostics: `failed` = reason code, `pad` = items | stack left << 24).
    pub fn trace_raw(&self, rays: &[PrimaryRay], mode: TraceMode) -> Result<Vec<RayOut>, GpuError> {
        self.trace_raw_as(rays, mode, rays.len())
    }

    /// [`GpuBackend::trace_raw`] with the threads per ray chosen for a batch of
    /// `nominal` rays ([`GpuBackend::split_for`]): the split changes the random
    /// streams, so a caller that cuts one batch into pieces ([`crate::MultiBackend`])
    /// passes the same `nominal` for every piece and the results do not depend
    /// on where the cuts fall or which device traced a piece.
    pub fn trace_raw_as(&self, rays: &[PrimaryRay], mode: TraceMode, nominal: usize) -> Result<Vec<RayOut>, GpuError> {
        let mut p = self.params;
        p.mode = Self::mode_word(mode);
        let render = mode != TraceMode::CastOnly;
        if render && self.needs_passes() {
            return Err(GpuError::Unsupported(format!("-aa {} with -ab {}: the irradiance cache runs through amb_passes::PassBackend", self.aa, self.params.ab)));
        }
        p.split = if render { self.split_for(nominal) } else { 1 };
        let k = p.split as usize;
        let mut ins: Vec<RayIn> = Vec::with_capacity(rays.len() * k);
        for r in rays {
            let base = self.eng.ray_in(r, self.seed);
            ins.push(base);
            for share in 1..k {
                // share `share` of the ray: its own random stream
                let seed = self.seed ^ candela_render::rng::mix64(0xC0FF_EE00 + share as u64);
                let mut t = self.eng.ray_in(r, seed);
                t.valid |= (share as u32) << 16;
                ins.push(t);
            }
        }
        let mut outs = self.eng.dispatch(render, p, &ins, &self.stats)?;
        if render { self.retry_limited(p, &ins, &mut outs)?; }
        if k == 1 { return Ok(outs); }
        // one result per ray: the shares' light summed, the rest from share 0
        Ok(outs.chunks(k).map(|sh| {
            let mut o = sh[0];
            for s in &sh[1..] {
                for c in 0..3 { o.value[c] += s.value[c]; }
                if o.failed == 0 { o.failed = s.failed; }
            }
            if o.failed != 0 { o.value = [0.0; 3]; }
            o
        }).collect())
    }

    /// Rays the driver's loop limiter cut short (code 7, software adapters) traced once
    /// more, each alone in its SIMD group: llvmpipe's 65535-iteration limiter counts the
    /// loops of all lanes of a group together (docs/gpu.md "Resumable render kernel"), and a
    /// single item may pass it with busy neighbours (house_pool at -ab 3: one `direct`
    /// over 14 sources with shadow chains through water and glazing, each a BVH walk of a
    /// 60k-triangle scene). The ray keeps its random stream (`RayIn.rng`), so its value is
    /// the one it would have had; a ray that fails again stays failed.
    fn retry_limited(&self, p: Params, ins: &[RayIn], outs: &mut [RayOut]) -> Result<(), GpuError> {
        const FAIL_LIMIT: u32 = 7;
        /// Threads per retried ray: one SIMD group of llvmpipe (8 lanes with AVX2, 16 with AVX-512).
        const SPACING: usize = 16;
        if !crate::device::is_software(&self.eng.ctx.info) { return Ok(()); }
        let idx: Vec<usize> = (0..outs.len()).filter(|&i| outs[i].failed == FAIL_LIMIT).collect();
        if idx.is_empty() { return Ok(()); }
        let mut none = ins[idx[0]];
        none.valid = 0;
        let mut again = Vec::with_capacity(idx.len() * SPACING);
        for &i in &idx {
            again.push(ins[i]);
            for _ in 1..SPACING { again.push(none); }
        }
        let res = self.eng.dispatch(true, p, &again, &self.stats)?;
        for (n, &i) in idx.iter().enumerate() { outs[i] = res[n * SPACING]; }
        Ok(())
    }

    /// Threads per primary ray for a batch of `nrays` (render kernel). With
    /// indirect light (`-ab` > 0) one thread per sensor leaves a large GPU
    /// mostly idle, so each ray's first ambient hemispheres are shared out
    /// among `split` threads (cell k goes to thread k mod split; every thread
    /// walks the rest of the tree, only share 0 counts the light that does not
    /// pass through those cells). Software adapters keep 1 (no gain on a CPU);
    /// `CANDELA_GPU_SPLIT=<n>` or [`GpuBackend::set_split`] fixes it.
    pub fn split_for(&self, nrays: usize) -> u32 {
        if self.params.ab <= 0 || self.params.ad <= 0 { return 1; }
        if let Some(k) = self.split { return k.clamp(1, 4096); }
        if crate::device::is_software(&self.eng.ctx.info) { return 1; }
        let want = self.eng.batch / nrays.max(1);
        (want as u32).clamp(1, (self.params.ad as u32).clamp(1, 256))
    }

    /// Fix the threads per primary ray (`None`: chosen per batch, see [`GpuBackend::split_for`]).
    pub fn set_split(&mut self, k: Option<u32>) { self.split = k; }

    /// Convert kernel results to [`Traced`] (counting failures).
    fn to_traced(&self, rays: &[PrimaryRay], mode: TraceMode, outs: &[RayOut], out: &mut [Traced]) {
        let c = self.eng.pk.centre;
        for ((o, g), r) in out.iter_mut().zip(outs.iter()).zip(rays.iter()) {
            let mut t = Traced { dist_first: 1e10, dist_eff: 1e10, obj: u32::MAX, modifier: u32::MAX, point: r.org, ..Default::default() };
            if r.dir != DVec3::ZERO {
                let v = glam::Vec3::from_array(g.value).as_dvec3();
                t.failed = g.failed != 0;
                if t.failed {
                    self.failures.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    self.fail_reasons[(g.failed as usize).min(NFAIL - 1)].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                } else { t.value = v; }
                t.dist_first = g.dist as f64;
                t.dist_eff = if g.deff >= 1e9 { 1e10 } else { g.deff as f64 };
                t.dist_unmirrored = g.dist as f64;
                t.dist_mirrored = 1e10;
                if g.dist < 1e9 || mode == TraceMode::IrradianceAtOrigin {
                    t.point = glam::Vec3::from_array(g.point).as_dvec3() + c;
                    t.normal = glam::Vec3::from_array(g.normal).as_dvec3();
                    t.normal_pert = t.normal;
                }
                t.obj = g.obj;
                t.modifier = g.modifier;
            }
            *o = t;
        }
    }

    /// Trace a batch, returning an error instead of failing rays on a device error.
    pub fn try_trace(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) -> Result<(), GpuError> {
        self.try_trace_as(rays, mode, out, rays.len())
    }

    /// True if `-ab` > 0 with `-aa` > 0: the ambient needs the cache built in
    /// passes ([`candela_render::amb_passes::PassBackend`] over this backend).
    pub fn needs_passes(&self) -> bool { self.params.ab > 0 && self.aa > 1e-7 }

    fn mode_word(mode: TraceMode) -> u32 { match mode { TraceMode::Value => 0, TraceMode::IrradianceAtOrigin => 1, TraceMode::CastOnly => 2 } }

    fn amb_query(&self, q: &Query) -> candela_render::amb_passes::AmbQuery {
        let v = |a: [f32; 3]| glam::Vec3::from_array(a).as_dvec3();
        candela_render::amb_passes::AmbQuery {
            ray: q.ray, pos: v(q.pos) + self.eng.pk.centre, ron: v(q.ron), nrm: v(q.nrm), coef: v(q.coef), weight: q.weight as f64,
            rlvl: q.rlvl, crtype: q.crtype, cext: v(q.cext), skip: q.skip, skip_inst: q.skip_inst,
        }
    }

    /// [`GpuBackend::try_trace`] with the split of a batch of `nominal` rays (see [`GpuBackend::trace_raw_as`]).
    pub fn try_trace_as(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], nominal: usize) -> Result<(), GpuError> {
        let outs = self.trace_raw_as(rays, mode, nominal)?;
        self.to_traced(rays, mode, &outs, out);
        Ok(())
    }

    /// True if the cache passes trace deferred points again with their ambient values
    /// (`complete`, `complete_samples`): where -dt skips shadow tests, whose threshold
    /// is a fraction of the point's light so far, ambient included (Radiance's direct()
    /// runs after the point's ambient). At -dt 0 the host adds the values instead.
    fn replays(&self) -> bool { self.params.dt > 0.0 && self.params.nsrc > 0 }

    /// Trace record sample rays `s` (mode 3) from their own level: with `defer`, their
    /// ambient at that level noted as queries (sorted by sample) or, with `replay`,
    /// taken from the given values.
    fn sample_dispatch(&self, s: &[candela_render::amb_passes::SampleRay], defer: bool, replay: Option<&[Vec<[f32; 3]>]>) -> Result<(Vec<candela_render::amb_passes::SampleOut>, Vec<Query>), GpuError> {
        use candela_render::amb_passes::SampleOut;
        use rayon::prelude::*;
        let c = self.eng.pk.centre;
        let mut p = self.params;
        p.mode = 3;
        p.split = 1;
        p.pad[0] = if defer { s.first().map(|r| r.level).unwrap_or(0) as u32 } else { u32::MAX };
        let ins: Vec<RayIn> = s.par_iter().enumerate().map(|(i, r)| RayIn {
            org: (r.org - c).as_vec3().to_array(), rmax: 0.0, dir: r.dir.as_vec3().to_array(),
            valid: replay.map_or(1, |v| !v[i].is_empty() as u32),
            rng: Pcg32::for_ray(self.seed ^ SAMPLE_SALT, r.index).words(),
        }).collect();
        let f = |v: glam::DVec3| v.as_vec3().to_array();
        let si: Vec<SampIn> = s.par_iter().map(|r| SampIn {
            cext: f(r.cext), weight: r.weight as f32, rtype: r.rtype, crtype: r.crtype, rlvl: r.rlvl, level: r.level,
            skip: r.skip, skip_inst: r.skip_inst, pad: [0; 2],
        }).collect();
        let qper = if defer && replay.is_none() { QUERIES_PER_RAY } else { 0 };
        let (outs, mut qs) = self.eng.dispatch_q(true, p, &ins, Some(&si), qper, replay, &self.stats)?;
        qs.par_sort_by_key(|q| q.ray);
        let so: Vec<SampleOut> = outs.par_iter().map(|o| SampleOut {
            value: glam::Vec3::from_array(o.value).as_dvec3(),
            dist: if o.deff >= 1e9 { 1e10 } else { o.deff as f64 },
            ok: o.failed == 0,
        }).collect();
        Ok((so, qs))
    }

    /// Device description.
    pub fn device(&self) -> String { self.eng.ctx.describe() }

    /// The run's per-source shadow-test statistics so far, (hits, tests) per source
    /// (`-dt`: kept only where -dt > 0; each starts at (1, 2)).
    pub fn source_stats(&self) -> Result<Vec<(u32, u32)>, GpuError> {
        let _g = self.eng.lock.lock().map_err(|_| GpuError::Runtime("lock poisoned".into()))?;
        let n = self.eng.pk.nsrc as usize;
        let b = self.eng.copy_back(&self.stats.stat, self.stats.stat.size())?;
        let w: &[u32] = bytemuck::cast_slice(&b);
        Ok((0..n).map(|i| (w[2 * i], w[2 * i + 1])).collect())
    }

    /// Leak tests (`plugaleak`) the device's cache lookups have cast so far.
    pub fn leak_tests(&self) -> u64 { self.leak_tests.load(std::sync::atomic::Ordering::Relaxed) }

    /// The device this backend runs on.
    pub fn context(&self) -> &GpuContext { &self.eng.ctx }

    /// Failed rays by reason so far (index = the kernel's code, see [`FAIL_REASONS`]).
    pub fn fail_counts(&self) -> [u64; NFAIL] {
        std::array::from_fn(|i| self.fail_reasons[i].load(std::sync::atomic::Ordering::Relaxed))
    }

    /// "n reason, ..." for the failed rays so far (empty if none).
    pub fn fail_summary(&self) -> String {
        let v: Vec<String> = self.fail_reasons.iter().enumerate()
            .map(|(i, c)| (i, c.load(std::sync::atomic::Ordering::Relaxed)))
            .filter(|&(_, c)| c > 0).map(|(i, c)| format!("{c} {}", FAIL_REASONS[i])).collect();
        v.join(", ")
    }
}

impl Backend for GpuBackend {
    fn trace_batch(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) {
        if let Err(e) = self.try_trace(rays, mode, out) {
            eprintln!("candela: GPU error: {e}");
            for o in out.iter_mut() { *o = Traced::failure(); }
            self.failures.fetch_add(out.len() as u64, std::sync::atomic::Ordering::Relaxed);
        }
    }
    fn describe(&self) -> String { format!("GPU, {}", self.eng.ctx.label()) }
    fn batch_hint(&self) -> usize { GPU_BATCH_HINT }
}

/// Rays per batch that keep a GPU busy ([`Backend::batch_hint`]).
pub const GPU_BATCH_HINT: usize = 1 << 16;

/// Queries a ray may note before the query buffer is full (the ray then fails).
const QUERIES_PER_RAY: u32 = 16;
const SAMPLE_SALT: u64 = 0x5EED_0F5A_3B1E_0002;

/// Per ray (or sample) of a batch of `n`, its queries' values `amb` in the order the
/// queries were noted (the kernel's replay input, `RVAL`).
fn replay_values(n: usize, queries: &[candela_render::amb_passes::AmbQuery], amb: &[candela_render::Color]) -> Vec<Vec<[f32; 3]>> {
    let mut per = vec![Vec::new(); n];
    for (q, a) in queries.iter().zip(amb) { per[q.ray as usize].push(a.as_vec3().to_array()); }
    per
}

/// The GPU's stages of the irradiance cache built in passes: the kernel notes
/// ambient evaluations at `Params::defer` (queries with their coefficient
/// product) and traces record sample rays (mode 3); the host resolves the
/// queries (candela_render::amb_passes).
impl candela_render::amb_passes::PassTracer for GpuBackend {
    fn defer(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) -> Vec<candela_render::amb_passes::AmbQuery> {
        let mut p = self.params;
        p.mode = Self::mode_word(mode);
        p.split = 1;
        p.pad[0] = 0;
        use rayon::prelude::*;
        let ins: Vec<RayIn> = rays.par_iter().map(|r| self.eng.ray_in(r, self.seed)).collect();
        match self.eng.dispatch_q(mode != TraceMode::CastOnly, p, &ins, None, QUERIES_PER_RAY, None, &self.stats) {
            Ok((outs, mut qs)) => {
                // queries arrive in the order threads appended them: put them in ray order
                // (stable: one ray's queries keep their order), as the CPU twin notes them,
                // so that record sites, and so the cache, do not depend on thread timing
                qs.par_sort_by_key(|q| q.ray);
                self.to_traced(rays, mode, &outs, out);
                qs.par_iter().filter(|q| !out[q.ray as usize].failed).map(|q| self.amb_query(q)).collect()
            }
            Err(e) => {
                eprintln!("candela: GPU error: {e}");
                for o in out.iter_mut() { *o = Traced::failure(); }
                self.failures.fetch_add(out.len() as u64, std::sync::atomic::Ordering::Relaxed);
                Vec::new()
            }
        }
    }

    fn complete(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], queries: &[candela_render::amb_passes::AmbQuery], amb: &[candela_render::Color]) {
        if self.replays() {
            // traced again with the values filled in, so that -dt's test sees each point's ambient
            let per = replay_values(rays.len(), queries, amb);
            let mut p = self.params;
            p.mode = Self::mode_word(mode);
            p.split = 1;
            p.pad[0] = 0;
            use rayon::prelude::*;
            let ins: Vec<RayIn> = rays.par_iter().zip(&per).map(|(r, v)| {
                let mut i = self.eng.ray_in(r, self.seed);
                if v.is_empty() { i.valid = 0; }
                i
            }).collect();
            match self.eng.dispatch_q(true, p, &ins, None, 0, Some(&per), &self.stats) {
                Ok((outs, _)) => {
                    let mut again = vec![Traced::default(); rays.len()];
                    self.to_traced(rays, mode, &outs, &mut again);
                    for ((o, a), v) in out.iter_mut().zip(again).zip(&per) { if !v.is_empty() && !o.failed { *o = a; } }
                }
                Err(e) => {
                    eprintln!("candela: GPU error: {e}");
                    for (o, v) in out.iter_mut().zip(&per) { if !v.is_empty() { *o = Traced::failure(); } }
                }
            }
            return;
        }
        for (q, a) in queries.iter().zip(amb) {
            let o = &mut out[q.ray as usize];
            if !o.failed { o.value += q.coef * *a; }
        }
    }

    fn samples(&self, s: &[candela_render::amb_passes::SampleRay], defer: bool) -> (Vec<candela_render::amb_passes::SampleOut>, Vec<candela_render::amb_passes::AmbQuery>) {
        use candela_render::amb_passes::SampleOut;
        use rayon::prelude::*;
        match self.sample_dispatch(s, defer, None) {
            Ok((so, qs)) => {
                let q = qs.par_iter().filter(|q| so[q.ray as usize].ok).map(|q| self.amb_query(q)).collect();
                (so, q)
            }
            Err(e) => {
                eprintln!("candela: GPU error: {e}");
                (vec![SampleOut::default(); s.len()], Vec::new())
            }
        }
    }

    fn complete_samples(&self, s: &[candela_render::amb_passes::SampleRay], outs: &mut [candela_render::amb_passes::SampleOut], queries: &[candela_render::amb_passes::AmbQuery], amb: &[candela_render::Color]) {
        if self.replays() && !s.is_empty() {
            let per = replay_values(s.len(), queries, amb);
            match self.sample_dispatch(s, true, Some(&per)) {
                Ok((again, _)) => { for ((o, a), v) in outs.iter_mut().zip(again).zip(&per) { if !v.is_empty() && o.ok { *o = a; } } }
                Err(e) => {
                    eprintln!("candela: GPU error: {e}");
                    for (o, v) in outs.iter_mut().zip(&per) { if !v.is_empty() { o.ok = false; } }
                }
            }
            return;
        }
        for (q, a) in queries.iter().zip(amb) {
            let o = &mut outs[q.ray as usize];
            if o.ok { o.value += q.coef * *a; }
        }
    }

    fn describe(&self) -> String { format!("GPU, {}", self.eng.ctx.describe()) }
    fn batch_hint(&self) -> usize { GPU_BATCH_HINT }

    fn lookup(&self, rd: &Renderer, qs: &[candela_render::amb_passes::AmbQuery], idx: &[usize], level: i32, order: Option<u64>) -> Option<Vec<Option<(candela_render::Color, f64)>>> {
        if !self.gpu_lookup { return None; }
        let c = self.eng.pk.centre;
        let cube = &rd.world.cube;
        let t0 = std::time::Instant::now();
        let flat = rd.ambcache.flat(DVec3::from_array(cube.org), cube.size, c);
        let t_flat = t0.elapsed().as_secs_f64();
        let f = |v: DVec3| v.as_vec3().to_array();
        let ins: Vec<LookIn> = idx.iter().map(|&k| {
            let q = &qs[k];
            LookIn { pos: f(q.pos - c), weight: q.weight as f32, ron: f(q.ron), level, nrm: f(q.nrm), skip: q.skip, skip_inst: q.skip_inst,
                seqlim: order.map_or(u32::MAX, |b| (b + k as u64).min(u32::MAX as u64 - 1) as u32), pad: [0; 2] }
        }).collect();
        let res = self.eng.amb_lookup(&self.params, &flat, rd.params.aa, rd.minarad, &ins);
        if self.eng.timing {
            eprintln!("gpu lookup: {} queries, {} records: flatten {:.4} s, total {:.4} s; {} leak tests so far", ins.len(), rd.ambcache.len(), t_flat, t0.elapsed().as_secs_f64(), self.leak_tests());
        }
        match res {
            Ok(v) => {
                self.leak_tests.fetch_add(v.iter().map(|o| o.leaks as u64).sum(), std::sync::atomic::Ordering::Relaxed);
                Some(v.iter().map(|o| (o.host == 0).then(|| (glam::Vec3::from_array(o.acol).as_dvec3(), o.wsum as f64))).collect())
            }
            Err(e) => {
                if !self.lookup_failed.swap(true, std::sync::atomic::Ordering::Relaxed) { eprintln!("candela: GPU cache lookups failed ({e}); looking up on the host"); }
                None
            }
        }
    }
}
