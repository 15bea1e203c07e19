//! Kernel generation: the WGSL template (kernel.wgsl) specialised at scene
//! load. `//{{CONSTS}}` becomes the layout constants of [`Packed`]; blocks
//! between `//#if NAME` and `//#endif` stay only if feature `NAME` is on, so
//! each scene compiles only the surface kinds, materials and sky functions it
//! uses.

use crate::pack::Packed;

/// The template.
pub const TEMPLATE: &str = include_str!("kernel.wgsl");

/// Kernel options.
#[derive(Clone, Copy, Debug)]
pub struct KernelOpts {
    /// Workgroup size.
    pub workgroup: u32,
    /// Ray tree stack entries per thread.
    pub stack: u32,
    /// Items processed per primary ray before it is marked failed.
    pub max_items: u32,
    /// Include the path tracer (`render` entry point), not only `cast`.
    pub render: bool,
    /// Loop iterations per thread and dispatch of the render kernel (None: by
    /// adapter, see [`crate::backend::SOFTWARE_BUDGET`]; unlimited on hardware).
    pub budget: Option<u32>,
    /// Include the traversal benchmark (`bench_main`, see [`crate::GpuIntersector::bench`]).
    pub bench: bool,
}

impl Default for KernelOpts {
    fn default() -> Self { KernelOpts { workgroup: 64, stack: 48, max_items: 1 << 22, render: true, budget: None, bench: false } }
}

/// Keep or drop `//#if` blocks (they nest).
pub fn preprocess(src: &str, on: &dyn Fn(&str) -> bool) -> String {
    let mut out = String::with_capacity(src.len());
    let mut stack: Vec<bool> = Vec::new();
    for line in src.lines() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix("//#if ") { stack.push(on(name.trim())); continue; }
        if t == "//#endif" { stack.pop(); continue; }
        if stack.iter().all(|&k| k) { out.push_str(line); out.push('\n'); }
    }
    out
}

/// Generate the kernel source for a packed scene.
pub fn generate(pk: &Packed, o: &KernelOpts) -> String {
    let f = pk.feat;
    let on = |n: &str| match n {
        "POLY" => f.poly, "SPHERE" => f.sphere, "CONE" => f.cone, "RING" => f.ring, "MESH" => f.mesh,
        "INST" => f.inst, "NORMAL" => f.normal, "GLASS" => f.glass, "DIELECTRIC" => f.dielectric,
        "SKYBR" => f.skybr, "PEREZ" => f.perez, "RENDER" => o.render, "BENCH" => o.bench,
        _ => false,
    };
    let off = &pk.off;
    let consts = format!(
        "const OFF_SURF: u32 = {}u;\nconst OFF_PRIM: u32 = {}u;\nconst OFF_POLY: u32 = {}u;\nconst OFF_VERT: u32 = {}u;\n\
         const OFF_SPHERE: u32 = {}u;\nconst OFF_CONE: u32 = {}u;\nconst OFF_RING: u32 = {}u;\nconst OFF_MTRI: u32 = {}u;\n\
         const OFF_MVERT: u32 = {}u;\nconst OFF_INST: u32 = {}u;\nconst OFF_MODMAP: u32 = {}u;\nconst OFF_MAT: u32 = {}u;\n\
         const OFF_PAT: u32 = {}u;\nconst OFF_SRC: u32 = {}u;\nconst WG: u32 = {}u;\nconst MAXSTACK: u32 = {}u;\nconst MAXITEMS: u32 = {}u;\n",
        off.surf, off.prim, off.poly, off.vert, off.sphere, off.cone, off.ring, off.mtri, off.mvert, off.inst,
        off.modmap, off.mat, off.pat, off.src, o.workgroup, o.stack, o.max_items);
    preprocess(TEMPLATE, &on).replace("//{{CONSTS}}", &consts)
}

