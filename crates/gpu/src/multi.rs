//! Several devices as one [`Backend`]: [`MultiBackend`].
//!
//! Every device holds the whole scene (one [`GpuBackend`] per device, all built
//! from the same [`Renderer`] and the same packed buffers). A batch of primary
//! rays is cut into chunks of one size ([`Plan`]); one host thread per device
//! takes the next chunk from a shared atomic counter (dynamic scheduling: a
//! fast device simply takes more chunks) and writes its results straight into
//! that chunk's part of `out`, so the output is in input order whatever the
//! order of completion.
//!
//! Results do not depend on which device traced a chunk: a ray's random stream
//! depends only on its `index` (and the seed), and the one per-batch choice
//! that changes the streams, the threads per ray of the GPU kernel
//! ([`GpuBackend::split_for`]), is made from the plan's chunk size, the same
//! for every chunk of a batch (see [`GpuBackend::trace_raw_as`]).
//!
//! A device that returns an error is retired: its chunk (and, with
//! [`Schedule::RoundRobin`], the rest of its share) is traced by the others;
//! rays no device could trace are returned `failed` and counted in
//! [`MultiBackend::lost`].
//!
//! The scheduler is generic over [`Shard`] (one device) so that its split and
//! merge logic is tested without a GPU; it lives in this crate, not in
//! candela-render, because the per-batch plan exists for the GPU kernel's
//! split and the only backend with several devices is the GPU (the CPU
//! backend already uses every core).

use crate::backend::{GpuBackend, FAIL_REASONS};
use crate::device::{AdapterPolicy, GpuContext};
use crate::pack::{pack_render, Packed};
use crate::shader::KernelOpts;
use crate::GpuError;
use candela_render::{Backend, PrimaryRay, Renderer, TraceMode, Traced};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Chunks per device a batch is cut into (some slack for dynamic balancing).
pub const CHUNKS_PER_DEVICE: usize = 4;
/// Smallest chunk unless fixed otherwise (a dispatch has a fixed cost:
/// buffers, submit, read-back); `CANDELA_GPU_CHUNK=<n>` fixes the chunk size.
pub const MIN_CHUNK: usize = 32;

/// How chunks are handed to devices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Schedule {
    /// The next free device takes the next chunk (shared atomic counter).
    Dynamic,
    /// Chunk i goes to live device i mod n (fixed assignment; for tests, and
    /// for comparing with the dynamic schedule).
    RoundRobin,
}

/// How one batch is cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// Rays in the whole batch.
    pub total: usize,
    /// Rays per chunk (the last chunk may be shorter).
    pub chunk: usize,
    /// Number of chunks.
    pub chunks: usize,
    /// Devices taking part.
    pub devices: usize,
}

impl Plan {
    /// The ray range of chunk `c`.
    pub fn range(&self, c: usize) -> std::ops::Range<usize> {
        let lo = c * self.chunk;
        lo..(lo + self.chunk).min(self.total)
    }
}

/// One device of a [`MultiBackend`].
pub trait Shard: Sync {
    /// Trace one chunk (`rays.len() == out.len()`, at most `plan.chunk`).
    /// `Err`: the device is unusable (the chunk goes to another device).
    fn trace_shard(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], plan: &Plan) -> Result<(), String>;
    /// The device, for messages.
    fn label(&self) -> String;
}

impl Shard for GpuBackend {
    fn trace_shard(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], plan: &Plan) -> Result<(), String> {
        // the split (threads per ray) of a nominal chunk: identical for every chunk of the batch
        self.try_trace_as(rays, mode, out, plan.chunk).map_err(|e| e.to_string())
    }
    fn label(&self) -> String { self.context().label() }
}

/// Work done by one device (all batches so far).
#[derive(Debug, Default)]
pub struct DeviceStats {
    pub chunks: AtomicU64,
    pub rays: AtomicU64,
    /// Time spent in its chunks, ns.
    pub busy_ns: AtomicU64,
}

/// Several devices as one backend (see the module documentation).
pub struct MultiBackend<S: Shard = GpuBackend> {
    shards: Vec<S>,
    stats: Vec<DeviceStats>,
    healthy: Vec<AtomicBool>,
    chunk: Option<usize>,
    min_chunk: usize,
    schedule: Schedule,
    /// Rays returned `failed` because no device could trace them (device errors).
    pub lost: AtomicU64,
}

impl<S: Shard> MultiBackend<S> {
    /// A backend over `shards` (at least one), dynamic schedule, chunk size from
    /// `CANDELA_GPU_CHUNK` or [`MultiBackend::plan`].
    pub fn new(shards: Vec<S>) -> Self {
        assert!(!shards.is_empty(), "MultiBackend needs at least one device");
        let n = shards.len();
        let chunk = std::env::var("CANDELA_GPU_CHUNK").ok().and_then(|v| v.trim().parse::<usize>().ok()).filter(|&c| c > 0);
        MultiBackend {
            shards,
            stats: (0..n).map(|_| DeviceStats::default()).collect(),
            healthy: (0..n).map(|_| AtomicBool::new(true)).collect(),
            chunk,
            min_chunk: MIN_CHUNK,
            schedule: Schedule::Dynamic,
            lost: AtomicU64::new(0),
        }
    }

    /// Fix the chunk size (`None`: chosen per batch).
    pub fn set_chunk(&mut self, chunk: Option<usize>) { self.chunk = chunk.map(|c| c.max(1)); }
    /// Smallest chunk when chosen per batch.
    pub fn set_min_chunk(&mut self, m: usize) { self.min_chunk = m.max(1); }
    /// Choose the schedule.
    pub fn set_schedule(&mut self, s: Schedule) { self.schedule = s; }

    /// The devices.
    pub fn shards(&self) -> &[S] { &self.shards }
    /// The devices, taken out.
    pub fn into_shards(self) -> Vec<S> { self.shards }
    /// Number of devices.
    pub fn len(&self) -> usize { self.shards.len() }
    /// Never true (kept for clippy's `len` rule).
    pub fn is_empty(&self) -> bool { self.shards.is_empty() }
    /// Work per device so far.
    pub fn stats(&self) -> &[DeviceStats] { &self.stats }
    /// Devices not retired after an error.
    pub fn live(&self) -> Vec<usize> { (0..self.shards.len()).filter(|&d| self.healthy[d].load(Ordering::Relaxed)).collect() }

    /// The cut of a batch of `total` rays over the live devices: a fixed chunk
    /// size if set, else `max(ceil(total / (devices x CHUNKS_PER_DEVICE)), min_chunk)`.
    pub fn plan(&self, total: usize) -> Plan {
        let devices = self.live().len().max(1);
        let chunk = self.chunk.unwrap_or_else(|| total.div_ceil(devices * CHUNKS_PER_DEVICE).max(self.min_chunk)).max(1);
        Plan { total, chunk, chunks: total.div_ceil(chunk), devices }
    }

    /// Per-device lines "label: c chunks, r rays, t s busy".
    pub fn report(&self) -> Vec<String> {
        self.shards.iter().zip(&self.stats).enumerate().map(|(d, (s, st))| {
            format!("device {d} {}: {} chunks, {} rays, {:.3} s busy{}", s.label(), st.chunks.load(Ordering::Relaxed),
                st.rays.load(Ordering::Relaxed), st.busy_ns.load(Ordering::Relaxed) as f64 * 1e-9,
                if self.healthy[d].load(Ordering::Relaxed) { "" } else { " (retired after an error)" })
        }).collect()
    }

    /// Trace chunk `c` of `rays` on device `d` into `slot`; false (and the
    /// device retired, the chunk queued in `retry`) on a device error.
    #[allow(clippy::too_many_arguments)]
    fn run_chunk(&self, d: usize, c: usize, rays: &[PrimaryRay], mode: TraceMode, plan: &Plan, slot: &Mutex<&mut [Traced]>, retry: &Mutex<Vec<usize>>) -> bool {
        let mut out = slot.lock().unwrap_or_else(|e| e.into_inner());
        let t0 = std::time::Instant::now();
        match self.shards[d].trace_shard(&rays[plan.range(c)], mode, &mut out, plan) {
            Ok(()) => {
                let st = &self.stats[d];
                st.chunks.fetch_add(1, Ordering::Relaxed);
                st.rays.fetch_add(out.len() as u64, Ordering::Relaxed);
                st.busy_ns.fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
                true
            }
            Err(e) => {
                if self.healthy[d].swap(false, Ordering::Relaxed) {
                    eprintln!("candela: GPU device {d} ({}) failed: {e}; its work goes to the other devices", self.shards[d].label());
                }
                retry.lock().unwrap_or_else(|e| e.into_inner()).push(c);
                false
            }
        }
    }
}

impl<S: Shard> Backend for MultiBackend<S> {
    fn trace_batch(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) {
        let n = rays.len().min(out.len());
        if n == 0 { return; }
        let (rays, out) = (&rays[..n], &mut out[..n]);
        let plan = self.plan(n);
        let live = self.live();
        let slots: Vec<Mutex<&mut [Traced]>> = out.chunks_mut(plan.chunk).map(Mutex::new).collect();
        let retry: Mutex<Vec<usize>> = Mutex::new(Vec::new());
        let next = AtomicUsize::new(0);
        let workers = live.len().min(plan.chunks);
        let schedule = self.schedule;
        let work = |w: usize, d: usize| match schedule {
            Schedule::Dynamic => loop {
                let again = retry.lock().unwrap_or_else(|e| e.into_inner()).pop();
                let c = match again {
                    Some(c) => c,
                    None => {
                        let c = next.fetch_add(1, Ordering::Relaxed);
                        if c >= plan.chunks { break; }
                        c
                    }
                };
                if !self.run_chunk(d, c, rays, mode, &plan, &slots[c], &retry) { break; }
            },
            Schedule::RoundRobin => {
                let mut c = w;
                while c < plan.chunks {
                    if !self.run_chunk(d, c, rays, mode, &plan, &slots[c], &retry) {
                        let mut r = retry.lock().unwrap_or_else(|e| e.into_inner());
                        r.extend((c + workers..plan.chunks).step_by(workers));
                        break;
                    }
                    c += workers;
                }
            }
        };
        if workers == 1 {
            work(0, live[0]);
        } else if workers > 1 {
            std::thread::scope(|s| {
                for (w, &d) in live.iter().take(workers).enumerate() {
                    let work = &work;
                    s.spawn(move || work(w, d));
                }
            });
        } else {
            // no live device: everything is lost
            retry.lock().unwrap_or_else(|e| e.into_inner()).extend(0..plan.chunks);
        }
        // chunks never handed out (every device failed before the counter ran out)
        if schedule == Schedule::Dynamic && workers > 0 {
            let from = next.load(Ordering::Relaxed).min(plan.chunks);
            retry.lock().unwrap_or_else(|e| e.into_inner()).extend(from..plan.chunks);
        }
        // chunks left by devices that failed (after the others had finished): any live device, else lost
        loop {
            let Some(c) = retry.lock().unwrap_or_else(|e| e.into_inner()).pop() else { break };
            match self.live().first() {
                Some(&d) => { self.run_chunk(d, c, rays, mode, &plan, &slots[c], &retry); }
                None => {
                    let mut o = slots[c].lock().unwrap_or_else(|e| e.into_inner());
                    for t in o.iter_mut() { *t = Traced::failure(); }
                    self.lost.fetch_add(o.len() as u64, Ordering::Relaxed);
                }
            }
        }
    }

    fn describe(&self) -> String {
        if self.shards.len() == 1 { return format!("GPU, {}", self.shards[0].label()); }
        let names: Vec<String> = self.shards.iter().map(|s| s.label()).collect();
        format!("{} GPUs: {}", self.shards.len(), names.join("; "))
    }
    fn batch_hint(&self) -> usize { crate::backend::GPU_BATCH_HINT * self.shards.len().max(1) }
}

impl MultiBackend<GpuBackend> {
    /// One [`GpuBackend`] per device of [`GpuContext::open_all`] (every suitable
    /// adapter; `CANDELA_GPU_LOGICAL`, `CANDELA_GPUS`) for `rd`'s scene.
    pub fn open(rd: &Renderer, policy: AdapterPolicy) -> Result<Self, GpuError> {
        let pk = pack_render(rd)?;
        let ctxs = GpuContext::open_all(policy)?;
        Self::from_contexts(rd, ctxs, &pk, KernelOpts::default())
    }

    /// One [`GpuBackend`] per context, all with the same scene buffers `pk`;
    /// the kernels are compiled on all devices at once (one host thread each).
    /// A device whose setup fails is left out (a line on stderr) unless all fail.
    pub fn from_contexts(rd: &Renderer, ctxs: Vec<GpuContext>, pk: &Packed, opts: KernelOpts) -> Result<Self, GpuError> {
        let built: Vec<Result<GpuBackend, GpuError>> = std::thread::scope(|s| {
            let hs: Vec<_> = ctxs.into_iter().map(|ctx| s.spawn(move || GpuBackend::with_context(rd, ctx, pk.clone(), opts))).collect();
            hs.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(GpuError::Runtime("device setup panicked".into())))).collect()
        });
        let mut devs = Vec::new();
        let mut errs = Vec::new();
        for b in built { match b { Ok(g) => devs.push(g), Err(e) => errs.push(e) } }
        if devs.is_empty() {
            return Err(errs.into_iter().next().unwrap_or_else(|| GpuError::NoAdapter("no device".into())));
        }
        for e in errs { eprintln!("candela: a GPU was left out: {e}"); }
        Ok(Self::new(devs))
    }

    /// The same devices, buffers and kernels with `rd`'s settings (see [`GpuBackend::with_params`]).
    pub fn with_params(&self, rd: &Renderer) -> Self {
        let mut m = Self::new(self.shards.iter().map(|g| g.with_params(rd)).collect());
        m.chunk = self.chunk;
        m.min_chunk = self.min_chunk;
        m.schedule = self.schedule;
        m
    }

    /// Failed rays so far, summed over the devices, plus [`MultiBackend::lost`].
    pub fn failures(&self) -> u64 {
        self.shards.iter().map(|g| g.failures.load(Ordering::Relaxed)).sum::<u64>() + self.lost.load(Ordering::Relaxed)
    }

    /// "n reason, ..." over all devices (empty if none failed).
    pub fn fail_summary(&self) -> String {
        let mut sum = [0u64; crate::backend::NFAIL];
        for g in &self.shards { for (s, c) in sum.iter_mut().zip(g.fail_counts()) { *s += c; } }
        let mut v: Vec<String> = sum.iter().enumerate().filter(|&(_, &c)| c > 0).map(|(i, c)| format!("{c} {}", FAIL_REASONS[i])).collect();
        let lost = self.lost.load(Ordering::Relaxed);
        if lost > 0 { v.push(format!("{lost} device error")); }
        v.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// A fake device: value.x = ray index, obj = device; records (device, first index, len).
    struct Fake {
        id: u32,
        log: std::sync::Arc<Mutex<Vec<(u32, u64, usize, Plan)>>>,
        /// Fail on the k-th call (0-based) and after.
        fail_from: Option<usize>,
        calls: AtomicUsize,
        delay_us: u64,
    }

    impl Shard for Fake {
        fn trace_shard(&self, rays: &[PrimaryRay], _mode: TraceMode, out: &mut [Traced], plan: &Plan) -> Result<(), String> {
            assert_eq!(rays.len(), out.len());
            assert!(!rays.is_empty() && rays.len() <= plan.chunk);
            let k = self.calls.fetch_add(1, Ordering::Relaxed);
            if self.fail_from.is_some_and(|f| k >= f) {
                // scribble first: a retried chunk must be overwritten completely
                for o in out.iter_mut() { o.value.x = -1.0; }
                return Err(format!("fake device {} broke", self.id));
            }
            if self.delay_us > 0 { std::thread::sleep(std::time::Duration::from_micros(self.delay_us * (1 + (rays[0].index % 3)))); }
            for (o, r) in out.iter_mut().zip(rays) {
                *o = Traced { value: DVec3::new(r.index as f64, 0.0, 0.0), obj: self.id, ..Default::default() };
            }
            self.log.lock().unwrap().push((self.id, rays[0].index, rays.len(), *plan));
            Ok(())
        }
        fn label(&self) -> String { format!("fake {}", self.id) }
    }

    type Log = std::sync::Arc<Mutex<Vec<(u32, u64, usize, Plan)>>>;

    fn fakes(n: usize, fail: &[(usize, usize)], delay_us: u64) -> (MultiBackend<Fake>, Log) {
        let log: Log = Default::default();
        let shards = (0..n).map(|i| Fake {
            id: i as u32, log: log.clone(), calls: AtomicUsize::new(0), delay_us,
            fail_from: fail.iter().find(|&&(d, _)| d == i).map(|&(_, k)| k),
        }).collect();
        let mut m = MultiBackend::new(shards);
        m.set_chunk(None);
        (m, log)
    }

    fn rays(n: usize) -> Vec<PrimaryRay> {
        // indices not equal to positions, to catch a mix-up of the two
        (0..n).map(|i| PrimaryRay { org: DVec3::ZERO, dir: DVec3::Z, rmax: 0.0, index: 1000 + 7 * i as u64 }).collect()
    }

    /// Trace, then check order, exact coverage and chunk shapes; returns the log.
    fn check(m: &MultiBackend<Fake>, log: &Log, n: usize) -> Vec<(u32, u64, usize, Plan)> {
        log.lock().unwrap().clear();
        let rs = rays(n);
        let mut out = vec![Traced { value: DVec3::splat(-9.0), ..Default::default() }; n];
        let plan = m.plan(n);
        m.trace_batch(&rs, TraceMode::Value, &mut out);
        for (i, (o, r)) in out.iter().zip(&rs).enumerate() {
            assert!(!o.failed, "ray {i} failed");
            assert_eq!(o.value.x, r.index as f64, "ray {i} out of order (n = {n})");
        }
        let mut l = log.lock().unwrap().clone();
        l.sort_by_key(|e| e.1);
        let mut at = 0usize;
        for (k, &(_, first, len, p)) in l.iter().enumerate() {
            assert_eq!(p, plan, "every chunk sees the batch's plan");
            assert_eq!(first, rs[at].index, "chunk {k} does not start where the previous ended");
            assert_eq!(len, plan.range(k).len(), "chunk {k} has the wrong length");
            at += len;
        }
        assert_eq!(at, n, "rays traced {at} != {n}");
        assert_eq!(l.len(), plan.chunks);
        l
    }

    #[test]
    fn split_merge_uneven_sizes() {
        for devs in [1usize, 2, 3, 5] {
            let (mut m, log) = fakes(devs, &[], 30);
            for chunk in [None, Some(1), Some(3), Some(64)] {
                m.set_chunk(chunk);
                m.set_min_chunk(if chunk.is_none() { 4 } else { 32 });
                for n in [1usize, 2, 7, 31, 100, 257, 1001] {
                    let p = m.plan(n);
                    assert!(p.chunk >= 1 && p.chunks * p.chunk >= n && (p.chunks - 1) * p.chunk < n, "{p:?}");
                    check(&m, &log, n);
                }
            }
        }
    }

    #[test]
    fn empty_batch_traces_nothing() {
        let (m, log) = fakes(3, &[], 0);
        let mut out: Vec<Traced> = Vec::new();
        m.trace_batch(&[], TraceMode::Value, &mut out);
        assert!(log.lock().unwrap().is_empty());
        assert_eq!(m.plan(0).chunks, 0);
    }

    #[test]
    fn more_devices_than_chunks() {
        let (mut m, log) = fakes(8, &[], 100);
        m.set_chunk(Some(2));
        let l = check(&m, &log, 5); // 3 chunks on 8 devices
        assert_eq!(l.len(), 3);
        let l = check(&m, &log, 1);
        assert_eq!(l.len(), 1);
        // chosen chunk: 10 rays with min chunk 32 -> one chunk, traced without extra threads
        m.set_chunk(None);
        assert_eq!(check(&m, &log, 10).len(), 1);
    }

    #[test]
    fn round_robin_assigns_by_chunk_number() {
        let (mut m, log) = fakes(3, &[], 0);
        m.set_schedule(Schedule::RoundRobin);
        m.set_chunk(Some(4));
        let l = check(&m, &log, 41); // 11 chunks
        for (k, e) in l.iter().enumerate() { assert_eq!(e.0 as usize, k % 3, "chunk {k}"); }
        let per: Vec<u64> = m.stats().iter().map(|s| s.chunks.load(Ordering::Relaxed)).collect();
        assert_eq!(per, vec![4, 4, 3]);
    }

    #[test]
    fn dynamic_schedule_uses_every_device() {
        // slow chunks: each device should get some of 64 (not asserted per device: timing), all covered
        let (mut m, log) = fakes(4, &[], 200);
        m.set_chunk(Some(2));
        let l = check(&m, &log, 128);
        let used: std::collections::HashSet<u32> = l.iter().map(|e| e.0).collect();
        eprintln!("dynamic: devices used {used:?}; {}", m.report().join(" | "));
        assert!(!used.is_empty());
    }

    #[test]
    fn failed_device_work_goes_elsewhere() {
        for sched in [Schedule::Dynamic, Schedule::RoundRobin] {
            // device 1 breaks on its second chunk
            let (mut m, log) = fakes(3, &[(1, 1)], 50);
            m.set_schedule(sched);
            m.set_chunk(Some(3));
            check(&m, &log, 100);
            assert_eq!(m.live(), vec![0, 2]);
            assert_eq!(m.lost.load(Ordering::Relaxed), 0);
            // later batches use the others only
            let l = check(&m, &log, 50);
            assert!(l.iter().all(|e| e.0 != 1));
        }
    }

    #[test]
    fn all_devices_failing_loses_rays_counted() {
        let (mut m, _log) = fakes(2, &[(0, 0), (1, 2)], 0);
        m.set_chunk(Some(5));
        let rs = rays(40);
        let mut out = vec![Traced::default(); 40];
        m.trace_batch(&rs, TraceMode::Value, &mut out);
        let ok = out.iter().filter(|t| !t.failed).count() as u64;
        assert_eq!(ok, 10, "device 1 traced two chunks before breaking");
        assert_eq!(m.lost.load(Ordering::Relaxed), 30);
        for (t, r) in out.iter().zip(&rs) {
            if t.failed { assert_eq!(t.value, DVec3::ZERO); assert_eq!(t.obj, u32::MAX); } else { assert_eq!(t.value.x, r.index as f64); }
        }
        // nothing live: the next batch is lost at once
        let mut out = vec![Traced::default(); 7];
        m.trace_batch(&rs[..7], TraceMode::Value, &mut out);
        assert!(out.iter().all(|t| t.failed));
        assert_eq!(m.lost.load(Ordering::Relaxed), 37);
    }
}
