//! The world, materials and sources packed into GPU buffers.
//!
//! Precision: the GPU has no f64, so every top-level position is stored in f32
//! relative to the scene cube centre `C` (origin rebasing): a point `p` is
//! stored as `p - C`, a plane offset `d = n·p` as `d - n·C`. Instanced
//! geometries keep their own local frames; their instance transforms absorb
//! `C`. Bounding boxes are rounded outward. See docs/gpu.md for the layout.
//!
//! Buffers: `nodes` (`array<vec4f>`, two per BVH node: `min.xyz, bits(index)`
//! and `max.xyz, bits(count)`) and `data` (`array<u32>`, every other record,
//! f32 stored as bits) with the section offsets of [`Offsets`].

use candela_geom::{SurfKind, World, FLAG_MATERIAL, FLAG_TRANSPARENT, NONE};
use candela_render::modifiers::{Alt, ModKind};
use candela_render::source::{SCYL, SDISTANT, SSKIP, SSPOT, SVIRTUAL};
use candela_render::Renderer;
use candela_scene::{ObjType, Xform};
use glam::DVec3;
use std::collections::HashMap;

use crate::GpuError;

mod brdf;

/// Word offsets of the sections of the data buffer.
#[derive(Clone, Copy, Debug, Default)]
pub struct Offsets {
    pub surf: u32,
    pub prim: u32,
    pub poly: u32,
    pub vert: u32,
    pub sphere: u32,
    pub cone: u32,
    pub ring: u32,
    pub mtri: u32,
    pub mvert: u32,
    /// Mesh vertex normals (3 words each, zero where the mesh has none).
    pub mnrm: u32,
    pub inst: u32,
    pub modmap: u32,
    pub mat: u32,
    pub pat: u32,
    pub src: u32,
    /// Real arguments of the patterns.
    pub parg: u32,
    /// Antimatter: per modifier its clip bit and counter mask (2 words; antimatter.wgsl).
    pub clip: u32,
}

/// Which kernel features the scene needs.
#[derive(Clone, Copy, Debug, Default)]
pub struct Features {
    pub poly: bool,
    pub sphere: bool,
    pub cone: bool,
    pub ring: bool,
    pub mesh: bool,
    pub inst: bool,
    pub normal: bool,
    pub glass: bool,
    pub dielectric: bool,
    /// Function-file patterns (brightfunc/colorfunc): generated WGSL in [`Packed::calpat`].
    pub calpat: bool,
    /// A patterned material may transmit shadow rays (plastic/metal with trans, glass,
    /// dielectric): `shadow_trans` evaluates patterns.
    pub calpat_shadow: bool,
    /// A directly sampled source (not SSKIP) has a pattern: `srcvalue` evaluates patterns.
    pub calpat_src: bool,
    /// ashik2 (`m_ashik`).
    pub ashik: bool,
    /// plastic2, metal2, trans2 (`m_aniso`).
    pub aniso: bool,
    /// mixfunc (`raymixture`).
    pub mix: bool,
    /// texfunc (normal perturbation, `raynormal`).
    pub tex: bool,
    /// plasfunc/metfunc/transfunc/*data (`m_brdf2`, wgsl/m_brdf.wgsl).
    pub brdf: bool,
    /// mixtext (`raymixtext`, wgsl/mixtext.wgsl).
    pub text: bool,
    /// A material with more than one pattern/texture in its chain (`raytexture`'s loop, patterns.wgsl).
    pub chain: bool,
    /// brighttext/colortext (`text_pattern`, patterns.wgsl).
    pub ptext: bool,
    /// antimatter (`m_clip`, clip sets: antimatter.wgsl).
    pub amat: bool,
    /// mirror (`m_mirror`: m_mirror.wgsl).
    pub mirror: bool,
    /// Virtual sources (mirrors with -dr > 0: m_mirror.wgsl).
    pub virt: bool,
}

/// Everything the kernels read.
#[derive(Clone, Debug, Default)]
pub struct Packed {
    pub nodes: Vec<[f32; 4]>,
    pub data: Vec<u32>,
    pub off: Offsets,
    pub feat: Features,
    /// The rebasing origin (scene cube centre).
    pub centre: DVec3,
    /// Scene cube size.
    pub size: f64,
    /// Number of light sources.
    pub nsrc: u32,
    /// Global surface index of each geometry's first surface.
    pub surf_base: Vec<u32>,
    /// The scene's pattern functions in WGSL (candela_cal::wgsl) plus `pat_args` and
    /// `pat_value` (by function set); empty without patterns. See `PatFuncs`.
    pub calpat: String,
}

fn fb(x: f64) -> u32 { (x as f32).to_bits() }

struct Buf {
    d: Vec<u32>,
}
impl Buf {
    fn f(&mut self, x: f64) { self.d.push(fb(x)); }
    fn v(&mut self, v: DVec3) { self.f(v.x); self.f(v.y); self.f(v.z); }
    fn u(&mut self, x: u32) { self.d.push(x); }
}

/// Round a box outward when going to f32.
fn box_f32(min: [f64; 3], max: [f64; 3], shift: DVec3, ext: f64) -> ([f32; 3], [f32; 3]) {
    let mut a = [0f32; 3];
    let mut b = [0f32; 3];
    for k in 0..3 {
        let lo = min[k] - shift[k];
        let hi = max[k] - shift[k];
        let pad = (lo.abs().max(hi.abs()) + ext) * 2e-6;
        a[k] = (lo - pad) as f32;
        b[k] = (hi + pad) as f32;
    }
    (a, b)
}

/// Rows `(m[0][j], m[1][j], m[2][j], t_j)` of an affine map `p -> p·m + t`.
fn xf_rows(x: &Xform, pre: DVec3, post: DVec3) -> [[f32; 4]; 3] {
    // out = (p + pre)·m + m[3] - post
    let m = &x.m;
    let mut r = [[0f32; 4]; 3];
    for j in 0..3 {
        let t = m[3][j] + pre.x * m[0][j] + pre.y * m[1][j] + pre.z * m[2][j] - post[j];
        r[j] = [m[0][j] as f32, m[1][j] as f32, m[2][j] as f32, t as f32];
    }
    r
}

/// Pack the geometry only (enough for the `cast` kernel).
pub fn pack_geometry(world: &World) -> Result<Packed, GpuError> {
    let c = DVec3::from_array(world.cube.org) + DVec3::splat(0.5 * world.cube.size);
    let size = world.cube.size;
    let mut feat = Features::default();
    // per-geometry bases
    let (mut surf_base, mut node_base, mut prim_base) = (Vec::new(), Vec::new(), Vec::new());
    let (mut poly_base, mut vert_base, mut sph_base, mut cone_base, mut ring_base, mut mtri_base, mut mvert_base, mut inst_base) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut n = [0u32; 10];
    for (gi, g) in world.geoms.iter().enumerate() {
        if gi > 0 && !g.instances.is_empty() {
            return Err(GpuError::Unsupported("instances nested inside instanced octrees".into()));
        }
        if g.smooth {
            // normals/uv only change shading; we use the flat normal (documented)
        }
        surf_base.push(n[0]); node_base.push(n[1]); prim_base.push(n[2]); poly_base.push(n[3]);
        vert_base.push(n[4]); sph_base.push(n[5]); cone_base.push(n[6]); ring_base.push(n[7]);
        mtri_base.push(n[8]); mvert_base.push(n[9]);
        inst_base.push(0);
        n[0] += g.surfaces.len() as u32; n[1] += g.bvh.nodes.len() as u32; n[2] += g.bvh.prims.len() as u32;
        n[3] += g.polys.len() as u32; n[4] += g.verts.len() as u32; n[5] += g.spheres.len() as u32;
        n[6] += g.cones.len() as u32; n[7] += g.rings.len() as u32; n[8] += g.mesh_tris.len() as u32;
        n[9] += g.mesh_verts.len() as u32;
    }
    let ninst = world.geoms[0].instances.len() as u32;
    let mut b = Buf { d: Vec::new() };
    let mut off = Offsets::default();
    // surfaces
    off.surf = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        for s in &g.surfaces {
            let k = s.kind();
            let idx = match k {
                SurfKind::Polygon => { feat.poly = true; poly_base[gi] + s.index }
                SurfKind::Sphere | SurfKind::Bubble => { feat.sphere = true; sph_base[gi] + s.index }
                SurfKind::Cone | SurfKind::Cup | SurfKind::Cylinder | SurfKind::Tube => { feat.cone = true; cone_base[gi] + s.index }
                SurfKind::Ring => { feat.ring = true; ring_base[gi] + s.index }
                SurfKind::MeshTri => { feat.mesh = true; mtri_base[gi] + s.index }
                SurfKind::Instance => { feat.inst = true; s.index }
            };
            b.u(s.kind); b.u(idx); b.u(s.obj); b.u(s.modifier);
        }
    }
    off.prim = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        for &p in &g.bvh.prims { b.u(surf_base[gi] + p); }
    }
    let shift = |gi: usize| if gi == 0 { c } else { DVec3::ZERO };
    off.poly = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for p in &g.polys {
            let nrm = DVec3::from_array(p.normal);
            b.v(nrm); b.f(p.offset - nrm.dot(sh)); b.u(vert_base[gi] + p.first); b.u(p.nv); b.u(p.axis); b.u(0);
        }
    }
    off.vert = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for v in &g.verts { b.v(DVec3::from_array(*v) - sh); }
    }
    off.sphere = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for s in &g.spheres { b.v(DVec3::from_array(s.c) - sh); b.f(s.r); }
    }
    off.cone = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for co in &g.cones {
            b.v(DVec3::from_array(co.p0) - sh); b.v(DVec3::from_array(co.axis)); b.f(co.len); b.f(co.r0); b.f(co.r1); b.f(co.slant);
        }
    }
    off.ring = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for r in &g.rings { b.v(DVec3::from_array(r.c) - sh); b.v(DVec3::from_array(r.n)); b.f(r.r0); b.f(r.r1); }
    }
    off.mtri = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for t in &g.mesh_tris {
            let nrm = DVec3::from_array(t.normal);
            for k in 0..3 { b.u(mvert_base[gi] + t.v[k]); }
            b.u(0); b.v(nrm); b.f(t.offset - nrm.dot(sh));
        }
    }
    off.mvert = b.d.len() as u32;
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        for v in &g.mesh_verts { b.v(DVec3::from_array(v.p) - sh); }
    }
    off.mnrm = b.d.len() as u32;
    for g in &world.geoms {
        for v in &g.mesh_verts { b.v(DVec3::from_array(v.n)); }
    }
    off.inst = b.d.len() as u32;
    for inst in &world.geoms[0].instances {
        // world(rebased) -> local: (p + C)·inv ; local -> world(rebased): p·fwd - C
        for row in xf_rows(&inst.inv, c, DVec3::ZERO) { for x in row { b.d.push(x.to_bits()); } }
        for row in xf_rows(&inst.fwd, DVec3::ZERO, c) { for x in row { b.d.push(x.to_bits()); } }
        b.u(node_base[inst.geom as usize]); b.u(inst.modifier); b.u(0); b.u(0);
    }
    let _ = (ninst, inst_base);
    // nodes
    let mut nodes = Vec::with_capacity(2 * n[1] as usize);
    for (gi, g) in world.geoms.iter().enumerate() {
        let sh = shift(gi);
        let bb = g.bvh.bounds();
        let ext = if bb.is_empty() { 0.0 } else { (bb.max - bb.min).max_element() };
        if g.bvh.prims.is_empty() {
            // an empty geometry: a leaf that nothing can hit
            nodes.push([1.0, 1.0, 1.0, f32::from_bits(0)]);
            nodes.push([-1.0, -1.0, -1.0, f32::from_bits(0)]);
            for _ in 1..g.bvh.nodes.len() { nodes.push([1.0, 1.0, 1.0, f32::from_bits(0)]); nodes.push([-1.0, -1.0, -1.0, f32::from_bits(0)]); }
            continue;
        }
        for nd in &g.bvh.nodes {
            let (lo, hi) = box_f32(nd.min, nd.max, sh, ext);
            let index = if nd.count == 0 { node_base[gi] + nd.index } else { prim_base[gi] + nd.index };
            nodes.push([lo[0], lo[1], lo[2], f32::from_bits(index)]);
            nodes.push([hi[0], hi[1], hi[2], f32::from_bits(nd.count)]);
        }
    }
    if nodes.is_empty() { nodes.push([1.0; 4]); nodes.push([-1.0; 4]); }
    // modifier map: rank only (materials filled by pack_render)
    off.modmap = b.d.len() as u32;
    for m in 0..world.objects.len() {
        let f = world.flags.get(m).copied().unwrap_or(FLAG_MATERIAL);
        let rank = if f & FLAG_MATERIAL == 0 { 0 } else if f & FLAG_TRANSPARENT != 0 { 1 } else { 2 };
        b.u((rank << 24) | 0xffffff);
    }
    off.mat = b.d.len() as u32;
    off.pat = off.mat;
    off.src = off.mat;
    off.parg = off.mat;
    off.clip = off.mat;
    if b.d.is_empty() { b.u(0); }
    Ok(Packed { nodes, data: b.d, off, feat, centre: c, size, nsrc: 0, surf_base, calpat: String::new() })
}

/// Key of a GPU material: the material modifier and the pattern applied with it (none or one).
type MatKey = (u32, Vec<u32>);

/// Words per source record (see `pack_render`; `SRCW` in kernel.wgsl).
pub const SRCW: usize = 36;

/// Words per pattern record (see [`MatBuilder::pattern`]).
pub const PATW: usize = 36;

/// The scene's pattern functions: one WGSL function per distinct expression
/// (same function file and expression text), generated by candela_cal::wgsl.
#[derive(Default)]
struct PatFuncs {
    /// (WGSL name, expression), in function-number order.
    items: Vec<(String, candela_cal::Expr)>,
    /// Call arguments each item takes after the env (data filter functions: 0 or 1).
    params: Vec<usize>,
    /// (function file as given, expression) -> function number.
    ix: HashMap<(String, String), u32>,
    /// Capacity of `CalEnv.arg`: the most real arguments a pattern passes (at least 32).
    max_args: u32,
    /// The most real arguments a pattern passes (what `pat_args` copies).
    most_args: usize,
    /// Function sets `[n, f0, f1, f2]` (n = 1 brightfunc, 3 colorfunc), one `pat_value` case each.
    sets: Vec<[u32; 4]>,
    /// Orientation sets `[3, fx, fy, fz]` of anisotropic materials, one `orient_value` case each.
    osets: Vec<[u32; 4]>,
    /// Mixture coefficient sets `[1, f, 0, 0]` (mixfunc), one `mix_value` case each.
    msets: Vec<[u32; 4]>,
    /// Texture sets `[3, fx, fy, fz]` (texfunc), one `tex_value` case each.
    tsets: Vec<[u32; 4]>,
    /// Data pattern sets (brightdata/colordata), `pat_value` cases `DSET_BASE + k`.
    dsets: Vec<DataSet>,
    /// Data arrays (`dat_interp{k}`): the array and its values' first word in OFF_PARG.
    arrays: Vec<(std::sync::Arc<candela_cal::data::DataArray>, usize)>,
    /// BRDF function sets and fonts (pack/brdf.rs).
    brdf: brdf::BrdfFuncs,
    /// Pictures already uploaded (colorpict): `Arc` address -> the arrays of red, green, blue.
    picts: HashMap<usize, [u32; 3]>,
    /// Fonts already uploaded (brighttext/colortext): `Arc` address -> first word in OFF_PARG.
    fonts: HashMap<usize, u32>,
}

/// The pattern sets (`pat_value` cases) and texture sets (`tex_value` cases) one
/// raytexture call site can reach.
type SiteSets = (std::collections::BTreeSet<u32>, std::collections::BTreeSet<u32>);

/// What the default case of a call site's own switch (`keep`: only the sets it reaches) does
/// before returning its neutral value: fail the ray, since the CPU would have evaluated the set.
fn patctx_fail(site_only: bool) -> &'static str { if site_only { "set_fail(FAIL_PATCTX); " } else { "" } }

/// `pat_value` case of the first data pattern set (pattern and data sets share the switch).
const DSET_BASE: u32 = 1000;

/// The patterns the GPU evaluates (named in refusals).
const PATTERNS_OK: &str = "patterns on the GPU: brightfunc, colorfunc, brightdata, colordata, colorpict, brighttext, colortext, texfunc";

/// The most patterns and textures in one material's chain (`raytexture`'s loop).
pub const MAXCHAIN: usize = 8;

/// Pattern record word 7: what `raytexture` does with the record (kernel.wgsl / patterns.wgsl).
pub const PK_FUNC: u32 = 0;
pub const PK_TEX: u32 = 1;
pub const PK_TEXT: u32 = 2;

/// A brightdata/colordata pattern: coordinate functions, then per channel a data
/// array and its filter function (trace.rs `Datapat`).
#[derive(Clone, PartialEq)]
struct DataSet {
    coords: Vec<u32>,
    /// Per channel: data array, filter function, the filter's arity as called (1, or 3
    /// for a colorpict filter of the three channel values).
    chans: Vec<(u32, u32, u32)>,
    /// colorpict (p_pict.rs `p_pict`): the arrays are indexed (y, x), the reverse of the
    /// coordinate functions' order, all three are interpolated first and each filter is
    /// called with the three values (or its own channel's alone).
    pict: bool,
}

/// Straight-line WGSL for one data array (data.rs `DataArray::eval`, its recursive
/// `interp` unrolled over the dimensions and the 2^n corners): `dat_interp{k}(x0, ..)`
/// reads the values at `OFF_PARG + base`, last dimension fastest.
pub fn data_wgsl(k: usize, d: &candela_cal::data::DataArray, base: usize) -> String {
    let nd = d.dims.len();
    let args: Vec<String> = (0..nd).map(|i| format!("x{i}: f32")).collect();
    let mut s = format!("/// Data array {k} ({nd} dimensions; data.rs `interp`, unrolled).\nfn dat_interp{k}({}) -> f32 {{\n", args.join(", "));
    let mut stride = vec![1usize; nd];
    for i in (0..nd.saturating_sub(1)).rev() { stride[i] = stride[i + 1] * d.dims[i + 1].ne; }
    for (i, dim) in d.dims.iter().enumerate() {
        let ne = dim.ne;
        s.push_str(&format!("    let t{i} = (x{i} - {:?}) / {:?} * {:?};\n", dim.org, dim.siz, (ne - 1) as f32));
        s.push_str(&format!("    let i{i} = clamp(trunc(t{i}), 0.0, {:?});\n", (ne - 2) as f32));
        // extrapolation: linear up to one cell, then harmonic taper (c0, c1)
        s.push_str(&format!("    var a{i} = i{i} + 1.0 - t{i}; var b{i} = t{i} - i{i};\n"));
        s.push_str(&format!("    if (t{i} > i{i} + 2.0) {{ a{i} = 1.0 / (i{i} - 1.0 - t{i}); b{i} = -2.0 * a{i}; }} else if (t{i} < i{i} - 1.0) {{ b{i} = 1.0 / (t{i} - i{i}); a{i} = -2.0 * b{i}; }}\n"));
        s.push_str(&format!("    let o{i} = u32(i{i}) * {}u;\n", stride[i]));
    }
    // the corner tree: level l's coefficient is the product of the chosen c's before it;
    // a subtree whose coefficient is within FTINY of 0 gives 0 (interp's first test)
    #[allow(clippy::too_many_arguments)]
    fn tree(l: usize, nd: usize, coef: &str, off: &str, base: usize, stride: &[usize], out: &mut String, tmp: &mut usize) -> String {
        let mut parts = Vec::new();
        for (bi, c) in [("0", format!("a{l}")), ("1", format!("b{l}"))] {
            let cc = if coef.is_empty() { c.clone() } else { format!("({c} * {coef})") };
            let o = if bi == "0" { format!("{off} + o{l}") } else { format!("{off} + o{l} + {}u", stride[l]) };
            if l + 1 == nd {
                parts.push(format!("bitcast<f32>(D[OFF_PARG + {base}u + {o}]) * {cc}"));
            } else {
                let v = format!("p{}", *tmp); *tmp += 1;
                out.push_str(&format!("    let {v} = {cc};\n"));
                let sub = tree(l + 1, nd, &v, &o, base, stride, out, tmp);
                parts.push(format!("select(0.0, {sub}, abs({v}) > FTINY)"));
            }
        }
        format!("({} + {})", parts[0], parts[1])
    }
    let mut pre = String::new();
    let mut tmp = 0;
    let e = tree(0, nd, "", "0u", base, &stride, &mut pre, &mut tmp);
    s.push_str(&pre);
    s.push_str(&format!("    return {e};\n}}\n"));
    s
}

/// Nested calls a recursive pattern function the cal compiler could not unroll
/// (weave.cal's `f_weave`, at most 3 deep) gets on the GPU. A deeper call sets
/// `CAL_EDEPTH` and the kernel marks the ray failed (`FAIL_RECURSION`): the GPU
/// never returns a value the CPU would not compute. Each level multiplies the code
/// by the function's recursive call sites (lavapipe inlines every call).
pub const PAT_RECURSION: u32 = 4;

fn cal_opts(max_args: u32) -> candela_cal::wgsl::WgslOptions {
    candela_cal::wgsl::WgslOptions { max_args, max_recursion: PAT_RECURSION, count_work: true }
}

impl PatFuncs {
    /// The data sets grouped by everything but their arrays (coordinate functions, filters,
    /// arities, picture order), in first-appearance order: each group is one `pat_value` case.
    fn dset_groups(&self) -> Vec<Vec<usize>> {
        let shape = |d: &DataSet| (d.coords.clone(), d.chans.iter().map(|&(_, f, a)| (f, a)).collect::<Vec<_>>(), d.pict);
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (k, d) in self.dsets.iter().enumerate() {
            match groups.iter_mut().find(|g| shape(&self.dsets[g[0]]) == shape(d)) {
                Some(g) => g.push(k),
                None => groups.push(vec![k]),
            }
        }
        groups
    }

    /// The call that interpolates channel `c`'s array of the data set in `ps` (group `g`):
    /// the array itself when the group has one member, else `dat_pick{g}_{c}(ps, ..)`, whose
    /// switch (appended to `picks` on first use) calls the member's array.
    fn dat_call(&self, g: usize, members: &[usize], c: usize, xs: &[String], picks: &mut String) -> String {
        if members.len() == 1 {
            return format!("dat_interp{}({})", self.dsets[members[0]].chans[c].0, xs.join(", "));
        }
        let name = format!("dat_pick{g}_{c}");
        if !picks.contains(&format!("fn {name}(")) {
            let params: Vec<String> = xs.iter().map(|x| format!("{x}: f32")).collect();
            picks.push_str(&format!("/// Channel {c}'s array of data set group {g}, by `pat_value` case.\nfn {name}(ps: u32, {}) -> f32 {{\n    switch ps {{\n", params.join(", ")));
            for &k in members {
                picks.push_str(&format!("        case {}u: {{ return dat_interp{}({}); }}\n", DSET_BASE + k as u32, self.dsets[k].chans[c].0, xs.join(", ")));
            }
            picks.push_str("        default: { return 0.0; }\n    }\n}\n");
        }
        format!("{name}(ps, {})", xs.join(", "))
    }

    /// The module of every function plus `pat_args` (copies a pattern's real
    /// arguments into the env) and `pat_value(set, env)`, one case per function set.
    ///
    /// Both are straight-line code: lavapipe runs every loop a SIMD group reaches at
    /// least once even where no lane takes its branch, and counts those iterations
    /// against its 65535-iteration limit (docs/gpu.md), so the pattern code,
    /// reached from the shadow chain and the materials, has no loops.
    ///
    /// `src_sets` / `shadow_sets`: the pattern and texture sets `srcvalue` / `shadow_trans`
    /// can reach, for their own `pat_value_src`, `tex_value_src` / `..._shadow` (each
    /// raytexture call site inlines the switch it calls, so a site that reaches few sets
    /// compiles only those).
    fn module(&self, rd: &Renderer, src_sets: Option<&SiteSets>, shadow_sets: Option<&SiteSets>) -> Result<String, GpuError> {
        if self.items.is_empty() { return Ok(String::new()); }
        let items: Vec<(&str, &candela_cal::Expr)> = self.items.iter().map(|(n, e)| (n.as_str(), e)).collect();
        let code = candela_cal::wgsl::generate_with(&rd.cal, &items, &cal_opts(self.max_args))
            .map_err(|e| GpuError::Unsupported(format!("pattern functions: {e}")))?;
        let mut s = code.source;
        s.push_str("\n/// Real arguments `base..base+na` of the OFF_PARG section into `env` (func.rs `RayEnv::arg`).\n");
        s.push_str("fn pat_args(env: ptr<function, CalEnv>, base: u32, na: u32) {\n    (*env).nargs = na;\n");
        for k in 0..self.most_args {
            s.push_str(&format!("    if (na > {k}u) {{ (*env).arg[{k}] = bitcast<f32>(D[OFF_PARG + base + {k}u]); }}\n"));
        }
        s.push_str("}\n");
        let mut picks = String::new();
        s.push_str(&self.pat_value_fn("pat_value", None, &mut picks));
        for (suffix, sets) in [("_src", src_sets), ("_shadow", shadow_sets)] {
            let Some((pk, tk)) = sets else { continue };
            s.push_str(&self.pat_value_fn(&format!("pat_value{suffix}"), Some(pk), &mut picks));
            if !self.tsets.is_empty() { s.push_str(&self.tex_value_fn(&format!("tex_value{suffix}"), Some(tk))); }
        }
        s.push_str(&picks);
        for (k, (d, base)) in self.arrays.iter().enumerate() { s.push_str(&data_wgsl(k, d, *base)); }
        self.brdf_module(&mut s);
        self.rest_module(&mut s);
        Ok(s)
    }

    /// `pat_value` (named `name`): the value of function or data set `ps` for `env`, a
    /// switch with one case per set, or with `keep` only the sets a call site can reach
    /// (`srcvalue`'s source patterns, `shadow_trans`'s transmitting materials'); there any
    /// other set fails the ray (FAIL_PATCTX) rather than give a value the CPU would not.
    fn pat_value_fn(&self, name: &str, keep: Option<&std::collections::BTreeSet<u32>>, picks: &mut String) -> String {
        let kept = |ps: u32| keep.is_none_or(|k| k.contains(&ps));
        let mut s = String::new();
        s.push_str("\n/// The value of function set `ps` for `env`: a brightfunc's grey or a colorfunc's\n");
        s.push_str("/// colour; 1 if an evaluation fails (the CPU keeps pcol, `shade_one`).\n");
        s.push_str(&format!("fn {name}(ps: u32, env: ptr<function, CalEnv>) -> vec3f {{\n    switch ps {{\n"));
        for (i, st) in self.sets.iter().enumerate() {
            if !kept(i as u32) { continue; }
            let f = |k: usize| &self.items[st[1 + k] as usize].0;
            if st[0] == 1 {
                s.push_str(&format!("        case {i}u: {{\n            let v = {}(env);\n            if ((*env).err != 0u || cal_bad(v)) {{ return vec3f(1.0); }}\n            return vec3f(v);\n        }}\n", f(0)));
            } else {
                s.push_str(&format!("        case {i}u: {{\n            let c = vec3f({}(env), {}(env), {}(env));\n            if ((*env).err != 0u || cal_bad(c.x) || cal_bad(c.y) || cal_bad(c.z)) {{ return vec3f(1.0); }}\n            return c;\n        }}\n", f(0), f(1), f(2)));
            }
        }
        // data sets that differ only in their arrays (a luminaire's candela tables: house_pool
        // has 30 brightdata patterns with one pair of functions) share one case, which picks
        // the array with `dat_pick{g}_{c}`: each case inlines its functions, and NVIDIA's
        // compiler took minutes over 30 copies
        let groups = self.dset_groups();
        for (g, members) in groups.iter().enumerate() {
            let ds = &self.dsets[members[0]];
            let sel: Vec<String> = members.iter().filter(|&&k| kept(DSET_BASE + k as u32)).map(|&k| format!("{}u", DSET_BASE + k as u32)).collect();
            if sel.is_empty() { continue; }
            // coordinates, then per channel the array and its filter; 1 (pcol kept) on any failure
            s.push_str(&format!("        case {}: {{\n", sel.join(", ")));
            let mut xs = Vec::new();
            for (i, &f) in ds.coords.iter().enumerate() {
                s.push_str(&format!("            let x{i} = {}(env);\n", self.items[f as usize].0));
                xs.push(format!("x{i}"));
            }
            let bad: Vec<String> = xs.iter().map(|x| format!("cal_bad({x})")).collect();
            s.push_str(&format!("            if ((*env).err != 0u{}{}) {{ return vec3f(1.0); }}\n", if bad.is_empty() { "" } else { " || " }, bad.join(" || ")));
            let mut cs = Vec::new();
            if ds.pict {
                // PictData::value(x, y): the arrays at (y, x), every channel before the filters
                xs.reverse();
                for c in 0..ds.chans.len() {
                    s.push_str(&format!("            let d{c} = {};\n", self.dat_call(g, members, c, &xs, picks)));
                }
            }
            for (c, &(_, filt, arity)) in ds.chans.iter().enumerate() {
                if !ds.pict { s.push_str(&format!("            let d{c} = {};\n", self.dat_call(g, members, c, &xs, picks))); }
                // the generated function takes the inputs up to the last it uses
                let np = self.params[filt as usize];
                let ins: Vec<String> = if arity == 3 { (0..np.min(3)).map(|k| format!(", d{k}")).collect() } else { (0..np.min(1)).map(|_| format!(", d{c}")).collect() };
                let call = format!("{}(env{})", self.items[filt as usize].0, ins.concat());
                s.push_str(&format!("            let v{c} = {call};\n            if ((*env).err != 0u || cal_bad(v{c})) {{ return vec3f(1.0); }}\n"));
                cs.push(format!("v{c}"));
            }
            if cs.len() == 1 { s.push_str("            return vec3f(v0);\n        }\n"); } else { s.push_str(&format!("            return vec3f({});\n        }}\n", cs.join(", "))); }
        }
        s.push_str(&format!("        default: {{ {}return vec3f(1.0); }}\n    }}\n}}\n", patctx_fail(keep.is_some())));
        s
    }

    /// `tex_value` (named `name`): the perturbation (x, y, z) of texture set `ts` for `env`
    /// (texfunc), w = 0 if an evaluation fails, else 1; with `keep` only those sets (as
    /// [`PatFuncs::pat_value_fn`], another set fails the ray).
    fn tex_value_fn(&self, name: &str, keep: Option<&std::collections::BTreeSet<u32>>) -> String {
        let mut s = String::new();
        s.push_str("\n/// The perturbation (x, y, z) of texture set `ts` for `env` (texfunc); w = 0 if an\n/// evaluation fails, else 1.\n");
        s.push_str(&format!("fn {name}(ts: u32, env: ptr<function, CalEnv>) -> vec4f {{\n    switch ts {{\n"));
        for (i, st) in self.tsets.iter().enumerate() {
            if keep.is_some_and(|k| !k.contains(&(i as u32))) { continue; }
            let f = |k: usize| &self.items[st[1 + k] as usize].0;
            s.push_str(&format!("        case {i}u: {{\n            let c = vec3f({}(env), {}(env), {}(env));\n            if ((*env).err != 0u || cal_bad(c.x) || cal_bad(c.y) || cal_bad(c.z)) {{ return vec4f(0.0); }}\n            return vec4f(c, 1.0);\n        }}\n", f(0), f(1), f(2)));
        }
        s.push_str(&format!("        default: {{ {}return vec4f(0.0); }}\n    }}\n}}\n", patctx_fail(keep.is_some())));
        s
    }

    /// `mix_value` and `orient_value` (mixfunc and orientation sets), `tex_value` (texfunc).
    fn rest_module(&self, s: &mut String) {
        if !self.msets.is_empty() {
            s.push_str("\n/// The mixing coefficient of set `ms` for `env` (mixfunc, trace.rs `Mixfunc`);\n");
            s.push_str("/// y = 0 if the evaluation fails, else 1.\n");
            s.push_str("fn mix_value(ms: u32, env: ptr<function, CalEnv>) -> vec2f {\n    switch ms {\n");
            for (i, st) in self.msets.iter().enumerate() {
                s.push_str(&format!("        case {i}u: {{\n            let v = {}(env);\n            if ((*env).err != 0u || cal_bad(v)) {{ return vec2f(0.0); }}\n            return vec2f(v, 1.0);\n        }}\n", self.items[st[1] as usize].0));
            }
            s.push_str("        default: { return vec2f(0.0); }\n    }\n}\n");
        }
        if !self.tsets.is_empty() { s.push_str(&self.tex_value_fn("tex_value", None)); }
        if !self.osets.is_empty() {
            s.push_str("\n/// The orientation vector (ux, uy, uz) of set `os` for `env` (m_aniso.rs `orient_frame`);\n");
            s.push_str("/// w = 0 if an evaluation fails (`eval_all` false), else 1.\n");
            s.push_str("fn orient_value(os: u32, env: ptr<function, CalEnv>) -> vec4f {\n    switch os {\n");
            for (i, st) in self.osets.iter().enumerate() {
                let f = |k: usize| &self.items[st[1 + k] as usize].0;
                s.push_str(&format!("        case {i}u: {{\n            let c = vec3f({}(env), {}(env), {}(env));\n            if ((*env).err != 0u || cal_bad(c.x) || cal_bad(c.y) || cal_bad(c.z)) {{ return vec4f(0.0); }}\n            return vec4f(c, 1.0);\n        }}\n", f(0), f(1), f(2)));
            }
            s.push_str("        default: { return vec4f(0.0); }\n    }\n}\n");
        }
    }
}

struct MatBuilder<'a> {
    rd: &'a Renderer,
    centre: DVec3,
    mats: Vec<[u32; 16]>,
    pats: Vec<[u32; PATW]>,
    /// Real arguments of the patterns (`OFF_PARG` section).
    pargs: Vec<u32>,
    funcs: PatFuncs,
    mat_ix: HashMap<MatKey, u32>,
    feat: Features,
    /// Antimatter: clip bit of each modifier an antimatter lists, and counter of each
    /// antimatter that shades (antimatter.wgsl).
    clip_bit: ModIndex,
    am_counter: ModIndex,
    /// The scene has virtual sources (patterns on mirrors are refused then).
    virt: bool,
}

impl<'a> MatBuilder<'a> {
    fn name(&self, m: u32) -> String {
        self.rd.world.objects.get(m as usize).map(|o| format!("{} {}", o.otype.name(), o.name)).unwrap_or_else(|| format!("#{m}"))
    }

    /// A function of a pattern modifier: its function number, generated on
    /// first use; refused (naming modifier, function and file) where the
    /// WGSL generator cannot compile it.
    fn function(&mut self, p: u32, file: &str, src: &str, e: &candela_cal::Expr, nargs: usize) -> Result<u32, GpuError> {
        self.function_kind(p, file, src, e, nargs, None)
    }

    /// [`MatBuilder::function`]; `called`: `src` names a function compiled with
    /// `compile_function` (a data filter, called with the value), not an expression.
    fn function_kind(&mut self, p: u32, file: &str, src: &str, e: &candela_cal::Expr, nargs: usize, called: Option<usize>) -> Result<u32, GpuError> {
        let key = (file.to_string(), match called { Some(n) => format!("{src}({n})"), None => src.to_string() });
        if let Some(&i) = self.funcs.ix.get(&key) { return Ok(i); }
        let i = self.funcs.items.len() as u32;
        let wname = format!("patf{i}");
        let max_args = (nargs as u32).max(32);
        // generated alone first, so that a refusal names this modifier, function and file
        let code = candela_cal::wgsl::generate_with(&self.rd.cal, &[(wname.as_str(), e)], &cal_opts(max_args)).map_err(|err| {
            GpuError::Unsupported(format!("{}: function \"{src}\" of {file}: cannot be compiled for the GPU ({err})", self.name(p)))
        })?;
        if self.rd.world.geoms.iter().any(|g| g.smooth) {
            // Lu/Lv ($26, $27) are mesh uv coordinates, which the GPU does not interpolate
            if code.source.contains("(*env).chan[25]") || code.source.contains("(*env).chan[26]") {
                return Err(GpuError::Unsupported(format!("{}: function \"{src}\" of {file} uses Lu/Lv (mesh uv) on a scene with uv meshes", self.name(p))));
            }
        }
        self.funcs.max_args = self.funcs.max_args.max(max_args);
        self.funcs.items.push((wname, e.clone()));
        self.funcs.params.push(code.params.first().copied().unwrap_or(0));
        self.funcs.ix.insert(key, i);
        Ok(i)
    }

    /// The pattern record of modifier `p` (brightfunc or colorfunc), `PATW` words:
    /// 0 function set (`pat_value` case), 1..3 function numbers, 4 real arguments,
    /// 5 their first word in the OFF_PARG section, 6 scale `sca`, 8..16 the
    /// world-to-function matrix `m[i][j]` at 8+3i+j, 17..19 its translation for
    /// rebased points (`C·m + t`), 20..22 the translation `t` itself. The
    /// transform is the CPU's `ModFunc::bxp` (func.rs), identity without one.
    fn pattern(&mut self, p: u32) -> Result<[u32; PATW], GpuError> {
        let md = self.rd.mods.get(p).ok_or_else(|| GpuError::Unsupported(format!("modifier {}", self.name(p))))?;
        let (f, nfun, ff) = match &md.kind {
            ModKind::Brightfunc(f) => (f, 1usize, 1usize),
            ModKind::Colorfunc(f) => (f, 3, 3),
            ModKind::Datapat { data, f, ndim } => return self.data_pattern(p, data, f, *ndim),
            ModKind::Texfunc(f) => {
                // a texture (trace.rs Texfunc): word 7 = 1, the forward transform and its
                // scale at 24..33 (identity without one)
                self.feat.tex = true;
                let mut r = self.func_record(p, f, 3, 3, 0, 3)?;
                r[7] = 1;
                let x = f.fxp.unwrap_or_else(candela_scene::Xform::identity);
                for i in 0..3 { for j in 0..3 { r[24 + 3 * i + j] = fb(x.m[i][j]); } }
                r[33] = fb(x.sca);
                return Ok(r);
            }
            ModKind::Text(tp) => return self.text_pattern(p, tp),
            ModKind::Pict(pp) => return self.pict_pattern(p, pp),
            _ => return Err(GpuError::Unsupported(format!("{} ({PATTERNS_OK})", self.name(p)))),
        };
        self.func_record(p, f, nfun, ff, 0, 0)
    }

    /// Is modifier `p` a texture (texfunc)?
    fn is_texture(&self, p: u32) -> bool {
        matches!(self.rd.mods.get(p).map(|m| &m.kind), Some(ModKind::Texfunc(_)))
    }

    /// The record of a brighttext/colortext modifier `p` (p_text.rs `p_text`, `Text::inside`):
    /// word 7 = `PK_TEXT`; 8..10 the anchor rebased (`anchor - C`), 11..13 the anchor as
    /// given (points inside an instance, mapped to its local frame), 14..16 the dual
    /// right vector, 17..19 the dual down vector, 21 the x scale (255, or the font's mean
    /// width + 255|spacing|), 22..24 the foreground factor, 25..27 the background
    /// factor (brighttext: grey), 28 the lines' first word in OFF_PARG, 29 the font's,
    /// 30 the number of lines. Lines: (width, characters, first character word) each;
    /// characters: (spacing, code) each. Font: 256 glyphs of (left | right << 8 |
    /// top << 16 | bottom << 24, vertices, first vertex word); vertices: x | y << 8.
    /// An undefined glyph is stored as an empty one at 128 (`inglyph` is false for both).
    fn text_pattern(&mut self, _p: u32, tp: &candela_render::p_text::TextPat) -> Result<[u32; PATW], GpuError> {
        use candela_render::p_text::TextKind;
        let t = &tp.text;
        let (fg, bg) = match &tp.kind {
            TextKind::Bright { fg, bg } => (DVec3::splat(*fg), DVec3::splat(*bg)),
            TextKind::Color { fg, bg } => (*fg, *bg),
            TextKind::Mix { .. } => unreachable!("mixtext is refused in resolve"),
        };
        self.feat.calpat = true;
        self.feat.ptext = true;
        let key = std::sync::Arc::as_ptr(&t.font) as usize;
        let fbase = match self.funcs.fonts.get(&key) {
            Some(&b) => b,
            None => {
                let base = self.pargs.len();
                self.pargs.resize(base + 3 * 256, 0);
                for (c, g) in t.font.glyphs.iter().enumerate().take(256) {
                    let w = base + 3 * c;
                    match g {
                        Some(g) => {
                            self.pargs[w] = g.left as u32 | (g.right as u32) << 8 | (g.top as u32) << 16 | (g.bottom as u32) << 24;
                            self.pargs[w + 1] = g.verts.len() as u32;
                            self.pargs[w + 2] = self.pargs.len() as u32;
                            for v in &g.verts { self.pargs.push(v[0] as u32 | (v[1] as u32) << 8); }
                        }
                        None => { self.pargs[w] = 0x8080_8080; self.pargs[w + 1] = 0; self.pargs[w + 2] = 0; }
                    }
                }
                self.funcs.fonts.insert(key, base as u32);
                base as u32
            }
        };
        let lbase = self.pargs.len();
        self.pargs.resize(lbase + 3 * t.lines.len(), 0);
        for (i, l) in t.lines.iter().enumerate() {
            let w = lbase + 3 * i;
            self.pargs[w] = l.width as u32;
            self.pargs[w + 1] = l.text.len() as u32;
            self.pargs[w + 2] = self.pargs.len() as u32;
            for (k, &c) in l.text.iter().enumerate() {
                self.pargs.push(l.spc.get(k).copied().unwrap_or(0) as u32);
                self.pargs.push(c as u32);
            }
        }
        let mut r = [0u32; PATW];
        let put = |r: &mut [u32; PATW], at: usize, v: DVec3| { r[at] = fb(v.x); r[at + 1] = fb(v.y); r[at + 2] = fb(v.z); };
        r[7] = PK_TEXT;
        put(&mut r, 8, t.anchor - self.centre);
        put(&mut r, 11, t.anchor);
        put(&mut r, 14, t.right);
        put(&mut r, 17, t.down);
        r[21] = fb(match t.spacing { Some(s) => t.font.mwidth as f64 + 255.0 * s.abs(), None => 255.0 });
        put(&mut r, 22, fg);
        put(&mut r, 25, bg);
        r[28] = lbase as u32;
        r[29] = fbase;
        r[30] = t.lines.len() as u32;
        Ok(r)
    }

    /// The record of a colorpict modifier `p` (p_pict.rs `p_pict`): a data set (`pict`)
    /// of the two coordinate functions, the picture's three channels as 2-D data arrays
    /// (uploaded once per picture) and the three filter functions; otherwise like
    /// [`MatBuilder::data_pattern`]'s.
    fn pict_pattern(&mut self, p: u32, pp: &candela_render::p_pict::PictPat) -> Result<[u32; PATW], GpuError> {
        let o = &self.rd.world.objects[p as usize];
        let file = o.sargs.get(4).cloned().unwrap_or_default();
        let f = &pp.f;
        let key = std::sync::Arc::as_ptr(&pp.pict) as usize;
        let arrs = match self.funcs.picts.get(&key) {
            Some(&a) => a,
            None => {
                let mut a = [0u32; 3];
                for (c, d) in pp.pict.chans.iter().enumerate() {
                    if d.dims.iter().any(|dm| dm.ne < 2) {
                        return Err(GpuError::Unsupported(format!("{}: a picture one pixel wide or high", self.name(p))));
                    }
                    let base = self.pargs.len();
                    for &v in &d.data { self.pargs.push(v.to_bits()); }
                    self.funcs.arrays.push((std::sync::Arc::new(d.clone()), base));
                    a[c] = self.funcs.arrays.len() as u32 - 1;
                }
                self.funcs.picts.insert(key, a);
                a
            }
        };
        let mut ds = DataSet { coords: Vec::new(), chans: Vec::new(), pict: true };
        for k in 0..2 {
            let src = o.sargs.get(5 + k).cloned().unwrap_or_default();
            ds.coords.push(self.function(p, &file, &src, &f.exprs[k], f.fargs.len())?);
        }
        for (c, (func, &one)) in pp.funcs.iter().zip(&pp.one_arg).enumerate() {
            let src = o.sargs.get(c).cloned().unwrap_or_default();
            let n = if one { 1 } else { 3 };
            let filt = self.function_kind(p, &file, &src, func, f.fargs.len(), Some(n))?;
            ds.chans.push((arrs[c], filt, n as u32));
        }
        let mut r = self.func_record_xf(p, f)?;
        r[0] = DSET_BASE + match self.funcs.dsets.iter().position(|s| *s == ds) {
            Some(i) => i as u32,
            None => { self.funcs.dsets.push(ds); self.funcs.dsets.len() as u32 - 1 }
        };
        Ok(r)
    }

    /// The record of a brightdata/colordata modifier `p` (trace.rs `Datapat`): like
    /// [`MatBuilder::pattern`]'s, word 0 the data set's `pat_value` case
    /// (`DSET_BASE + k`); the arrays' values go to the OFF_PARG section, read by
    /// generated straight-line interpolation (`data_wgsl`).
    fn data_pattern(&mut self, p: u32, data: &[std::sync::Arc<candela_cal::data::DataArray>], f: &candela_render::func::ModFunc, ndim: usize) -> Result<[u32; PATW], GpuError> {
        let o = &self.rd.world.objects[p as usize];
        let nch = data.len();
        let ff = if nch == 1 { 2 } else { 6 };
        let file = o.sargs.get(ff).cloned().unwrap_or_default();
        for d in data {
            if d.dims.iter().any(|dm| dm.p.is_some()) {
                return Err(GpuError::Unsupported(format!("{}: data file with explicit (uneven) coordinates", self.name(p))));
            }
            if d.dims.iter().any(|dm| dm.ne < 2) || d.dims.len() != ndim {
                return Err(GpuError::Unsupported(format!("{}: data file with a one-point dimension", self.name(p))));
            }
        }
        let mut ds = DataSet { coords: Vec::new(), chans: Vec::new(), pict: false };
        for k in 0..ndim {
            let src = o.sargs.get(ff + 1 + k).cloned().unwrap_or_default();
            ds.coords.push(self.function(p, &file, &src, &f.exprs[k], f.fargs.len())?);
        }
        for (c, d) in data.iter().enumerate() {
            let arr = match self.funcs.arrays.iter().position(|(a, _)| std::sync::Arc::ptr_eq(a, d)) {
                Some(i) => i as u32,
                None => {
                    let base = self.pargs.len();
                    for &v in &d.data { self.pargs.push(v.to_bits()); }
                    self.funcs.arrays.push((d.clone(), base));
                    self.funcs.arrays.len() as u32 - 1
                }
            };
            let src = o.sargs.get(c).cloned().unwrap_or_default();
            let filt = self.function_kind(p, &file, &src, &f.exprs[ndim + c], f.fargs.len(), Some(1))?;
            ds.chans.push((arr, filt, 1));
        }
        let mut r = self.func_record_xf(p, f)?;
        r[0] = DSET_BASE + match self.funcs.dsets.iter().position(|s| *s == ds) {
            Some(i) => i as u32,
            None => { self.funcs.dsets.push(ds); self.funcs.dsets.len() as u32 - 1 }
        };
        Ok(r)
    }

    /// The orientation record of anisotropic material `m` (plastic2, metal2, trans2,
    /// ashik2: the three expressions ux uy uz of its function file, m_aniso.rs
    /// `orient_frame`): a record like [`MatBuilder::pattern`]'s whose word 0 is the
    /// `orient_value` case, plus the function-to-world matrix (`ModFunc::fxp`,
    /// identity without one) at 24+3i+j.
    fn orient(&mut self, m: u32, f: &candela_render::func::ModFunc) -> Result<u32, GpuError> {
        let mut r = self.func_record(m, f, 3, 3, 0, 1)?;
        let x = f.fxp.unwrap_or_else(candela_scene::Xform::identity);
        for i in 0..3 { for j in 0..3 { r[24 + 3 * i + j] = fb(x.m[i][j]); } }
        self.pats.push(r);
        Ok(self.pats.len() as u32 - 1)
    }

    /// A function record (see [`MatBuilder::pattern`]) of modifier `p` with
    /// `nfun` expressions (string arguments 0..nfun) of the function file named
    /// by string argument `ff`; `orient`: an orientation set (`orient_value`)
    /// instead of a pattern set (`pat_value`).
    /// `first`: string argument of the first expression; `which`: 0 a pattern set
    /// (`pat_value`), 1 an orientation set (`orient_value`), 2 a mixture coefficient
    /// (`mix_value`).
    fn func_record(&mut self, p: u32, f: &candela_render::func::ModFunc, nfun: usize, ff: usize, first: usize, which: u32) -> Result<[u32; PATW], GpuError> {
        let o = &self.rd.world.objects[p as usize];
        let file = o.sargs.get(ff).cloned().unwrap_or_default();
        let srcs: Vec<String> = (0..nfun).map(|k| o.sargs.get(first + k).cloned().unwrap_or_default()).collect();
        let mut r = [0u32; PATW];
        let mut set = [nfun as u32, 0, 0, 0];
        for k in 0..nfun {
            r[1 + k] = self.function(p, &file, &srcs[k], &f.exprs[k], f.fargs.len())?;
            set[1 + k] = r[1 + k];
        }
        let sets = match which { 1 => &mut self.funcs.osets, 2 => &mut self.funcs.msets, 3 => &mut self.funcs.tsets, _ => &mut self.funcs.sets };
        let si = match sets.iter().position(|s| *s == set) {
            Some(i) => i as u32,
            None => { sets.push(set); sets.len() as u32 - 1 }
        };
        let mut rx = self.func_record_xf(p, f)?;
        rx[0] = si;
        rx[1..4].copy_from_slice(&r[1..4]);
        Ok(rx)
    }

    /// Words 4..22 of a function record: real arguments and transform of `f` (modifier `p`).
    fn func_record_xf(&mut self, _p: u32, f: &candela_render::func::ModFunc) -> Result<[u32; PATW], GpuError> {
        let mut r = [0u32; PATW];
        self.funcs.most_args = self.funcs.most_args.max(f.fargs.len());
        r[4] = f.fargs.len() as u32;
        r[5] = self.pargs.len() as u32;
        for &a in &f.fargs { self.pargs.push(fb(a)); }
        let x = f.bxp.unwrap_or_else(candela_scene::Xform::identity);
        r[6] = fb(x.sca);
        for i in 0..3 { for j in 0..3 { r[8 + 3 * i + j] = fb(x.m[i][j]); } }
        let c = self.centre;
        for j in 0..3 {
            r[17 + j] = fb(c.x * x.m[0][j] + c.y * x.m[1][j] + c.z * x.m[2][j] + x.m[3][j]);
            r[20 + j] = fb(x.m[3][j]);
        }
        self.feat.calpat = true;
        Ok(r)
    }

    /// Resolve a surface modifier into a GPU material (NONE = void): the first
    /// material of the chain and the pattern before or after it (`raytexture`).
    fn resolve(&mut self, m0: u32) -> Result<u32, GpuError> {
        if m0 == NONE { return Ok(NONE); }
        let mut pats = Vec::new();
        let mut m = m0;
        let mut mat = NONE;
        let mut guard = 0;
        while m != NONE && guard < 100 {
            guard += 1;
            let md = self.rd.mods.get(m).ok_or_else(|| GpuError::Unsupported(format!("modifier {}", self.name(m))))?;
            if md.is_material() {
                if mat == NONE { mat = m; } else { break; }
            } else if let ModKind::Mixfunc { .. } = md.kind {
                // a mixture shades like a material; its own modifiers are not applied
                // (the CPU's raymixture shades each part with its own chain); textures
                // before it perturb both parts (they inherit the ray's pert)
                if let Some(&pp) = pats.iter().find(|&&pp| !self.is_texture(pp)) {
                    return Err(GpuError::Unsupported(format!("{} modified by {} (a pattern other than a texture before a mixture)", self.name(m), self.name(pp))));
                }
                mat = m;
                break;
            } else if matches!(&md.kind, ModKind::Text(t) if matches!(t.kind, candela_render::p_text::TextKind::Mix { .. })) {
                // mixtext (pack/brdf.rs): a mixture, parts resolved on their own
                if let Some(&pp) = pats.first() {
                    return Err(GpuError::Unsupported(format!("{} modified by {} (a pattern before mixtext)", self.name(m), self.name(pp))));
                }
                mat = m;
                break;
            } else {
                let ok = match &md.kind {
                    ModKind::Brightfunc(_) | ModKind::Colorfunc(_) | ModKind::Datapat { .. } | ModKind::Texfunc(_) | ModKind::Pict(_) => true,
                    ModKind::Text(tp) => !matches!(tp.kind, candela_render::p_text::TextKind::Mix { .. }),
                    _ => false,
                };
                if !ok { return Err(GpuError::Unsupported(format!("{} ({PATTERNS_OK})", self.name(m)))); }
                // the whole chain, in the CPU's order (rayshade's walk to the material,
                // then raytexture's from it); at most MAXCHAIN (the kernel's loop)
                if pats.len() >= MAXCHAIN { return Err(GpuError::Unsupported(format!("more than {MAXCHAIN} patterns on {}", self.name(m0)))); }
                pats.push(m);
            }
            m = md.omod;
        }
        if mat == NONE { return Ok(NONE); }
        let key = (mat, pats.clone());
        if let Some(&i) = self.mat_ix.get(&key) { return Ok(i); }
        let md = self.rd.mods.get(mat).expect("material");
        let mut r = [0u32; 16];
        r[1] = if pats.is_empty() { NONE } else { self.pats.len() as u32 };
        r[3] = pats.len() as u32;
        if pats.len() > 1 { self.feat.chain = true; }
        for &p in &pats {
            let rec = self.pattern(p)?;
            self.pats.push(rec);
        }
        let set_col = |r: &mut [u32; 16], c: DVec3| { r[4] = fb(c.x); r[5] = fb(c.y); r[6] = fb(c.z); };
        match &md.kind {
            ModKind::Normal(nm) => {
                self.feat.normal = true;
                r[0] = 1;
                r[2] = (nm.metal as u32) | ((nm.trans.is_some() as u32) << 1);
                set_col(&mut r, nm.color);
                r[7] = fb(nm.spec); r[8] = fb(nm.rough);
                if let Some((t, ts)) = nm.trans { r[9] = fb(t); r[10] = fb(ts); }
            }
            ModKind::Glass { color, rindex } => { self.feat.glass = true; r[0] = 2; set_col(&mut r, *color); r[7] = fb(*rindex); }
            ModKind::Dielectric { color, rindex } => { self.feat.dielectric = true; r[0] = 3; set_col(&mut r, *color); r[7] = fb(*rindex); }
            ModKind::Interface { c1, n1, c2, n2 } => {
                // a dielectric with a second medium on the normal's side (flag 1: n2, c2)
                self.feat.dielectric = true; r[0] = 3; r[2] = 1; set_col(&mut r, *c1); r[7] = fb(*n1);
                r[8] = fb(*n2); r[9] = fb(c2.x); r[10] = fb(c2.y); r[11] = fb(c2.z);
            }
            ModKind::Light { color } => { r[0] = 4; set_col(&mut r, *color); }
            ModKind::Spot { color, siz, aim, .. } => {
                // a light with a cone (m_light's spotlight test): flag 1, siz, aim
                r[0] = 4; r[2] = 1; set_col(&mut r, *color);
                r[7] = fb(*siz); r[8] = fb(aim.x); r[9] = fb(aim.y); r[10] = fb(aim.z);
            }
            ModKind::Illum { color, alt } => {
                if let Alt::Mod(_) = alt { return Err(GpuError::Unsupported(format!("{} with an alternate material", self.name(mat)))); }
                r[0] = 5; set_col(&mut r, *color);
            }
            ModKind::Glow { color, maxrad } => { r[0] = 6; set_col(&mut r, *color); r[7] = fb(*maxrad); }
            ModKind::Ashik(a) => {
                // ashik2 (m_ashik.rs): color, scolor, upow, vpow, orientation record
                self.feat.ashik = true;
                r[0] = 7; set_col(&mut r, a.color);
                r[7] = fb(a.scolor.x); r[8] = fb(a.scolor.y); r[9] = fb(a.scolor.z);
                r[10] = fb(a.upow); r[11] = fb(a.vpow);
                r[12] = self.orient(mat, &a.f)?;
            }
            ModKind::Mixfunc { fore, back, f } => {
                // mixfunc (trace.rs `raymixture`): the parts' GPU materials (each its own
                // chain) and the coefficient function record; shaded as two queued items
                self.feat.mix = true;
                r[0] = 9;
                let mut parts = [NONE; 2];
                for (k, &pm) in [*fore, *back].iter().enumerate() {
                    let gm = self.resolve(pm)?;
                    // shadow rays through a mixture are blocked on the GPU: only parts
                    // that block them on the CPU too (plastic/metal without trans, the
                    // anisotropic types, whose shadow rays stop even for trans2, mixtures of them)
                    let opaque = gm != NONE && match self.mats[gm as usize][0] { 1 => self.mats[gm as usize][2] & 2 == 0, 7..=10 => true, _ => false };
                    if !opaque {
                        return Err(GpuError::Unsupported(format!("{} with a transparent, void or emitting part ({})", self.name(mat), if pm == NONE { "void".to_string() } else { self.name(pm) })));
                    }
                    // a texture before the mixture: the parts must use the perturbed normal
                    let plain = self.mats[gm as usize][0] == 1 && self.mats[gm as usize][2] & 2 == 0;
                    if !pats.is_empty() && !plain {
                        return Err(GpuError::Unsupported(format!("{} under {} with a part other than plastic/metal ({})", self.name(mat), self.name(pats[0]), self.name(pm))));
                    }
                    parts[k] = gm;
                }
                r[12] = parts[0];
                r[13] = parts[1];
                let rec = self.func_record(mat, f, 1, 3, 2, 2)?;
                self.pats.push(rec);
                r[14] = self.pats.len() as u32 - 1;
            }
            ModKind::Aniso(a) => {
                // plastic2/metal2/trans2 (m_aniso.rs): flags metal | trans << 1, spec, urough,
                // vrough, trans, tspec, orientation record
                self.feat.aniso = true;
                r[0] = 8; set_col(&mut r, a.color);
                r[2] = (a.metal as u32) | ((a.trans.is_some() as u32) << 1);
                r[7] = fb(a.spec); r[8] = fb(a.urough); r[9] = fb(a.vrough);
                if let Some((t, ts)) = a.trans { r[10] = fb(t); r[11] = fb(ts); }
                r[12] = self.orient(mat, &a.f)?;
            }
            ModKind::Brdf2(b) => self.brdf2(mat, b, &mut r)?,
            ModKind::Text(t) => self.mixtext(mat, t, &mut r)?,
            ModKind::Antimatter { clip, shade } => {
                // antimatter (antimatter.wgsl): clip mask, counter, the material it shades with
                self.feat.amat = true;
                if !pats.is_empty() { return Err(GpuError::Unsupported(format!("{} on {}", self.name(pats[0]), self.name(mat)))); }
                r[0] = 12;
                let mut mask = 0u32;
                for c in clip { mask |= 1 << self.clip_bit[c]; }
                r[8] = mask;
                r[9] = NONE;
                r[12] = NONE;
                if *shade != NONE {
                    r[9] = self.am_counter[&mat];
                    let gm = self.resolve(*shade)?;
                    let t = if gm == NONE { 0 } else { self.mats[gm as usize][0] };
                    // (a dielectric applies the ray's extinction itself: raytrace leaves it
                    // to the dielectric an antimatter shades with, kernel.wgsl `am_shades`)
                    if gm == NONE || matches!(t, 9..=13) {
                        return Err(GpuError::Unsupported(format!("{} shading with {} (void, a mixture, antimatter or a mirror)", self.name(mat), self.name(*shade))));
                    }
                    r[12] = gm;
                }
            }
            ModKind::Mirror { color, alt } => {
                // mirror (m_mirror.wgsl): colour, alternate material (flags: 1 void, 2 a
                // material, 4 it is transparent)
                self.feat.mirror = true;
                r[0] = 13; set_col(&mut r, *color);
                if self.virt && pats.iter().any(|&p| !matches!(self.rd.mods.get(p).map(|m| &m.kind), Some(ModKind::Texfunc(_)))) {
                    return Err(GpuError::Unsupported(format!("{} on {} (a pattern on a mirror with virtual sources)", self.name(pats[0]), self.name(mat))));
                }
                r[12] = NONE;
                match alt {
                    Alt::None => {}
                    Alt::Void => r[2] = 1,
                    Alt::Mod(am) => {
                        let Some(amat) = self.rd.mods.find_material(*am) else {
                            return Err(GpuError::Unsupported(format!("{} with an alternate {} that is no material", self.name(mat), self.name(*am))));
                        };
                        let transp = self.rd.mods.get(amat).map(|m| m.is_transparent()).unwrap_or(false);
                        let gm = self.resolve(*am)?;
                        let t = if gm == NONE { 0 } else { self.mats[gm as usize][0] };
                        if gm == NONE || matches!(t, 3 | 10..=13) {
                            return Err(GpuError::Unsupported(format!("{} with alternate {} (a dielectric, a BRDF function, mixtext, antimatter or a mirror)", self.name(mat), self.name(*am))));
                        }
                        r[2] = 2 | ((transp as u32) << 2);
                        r[12] = gm;
                    }
                }
            }
            _ => return Err(GpuError::Unsupported(format!("material {}", self.name(mat)))),
        }
        if let Some(&tp) = pats.iter().find(|&&p| self.is_texture(p)) {
            if !(matches!(r[0], 2 | 4..=6 | 9 | 10 | 13) || r[0] == 1 && r[2] & 2 == 0) {
                return Err(GpuError::Unsupported(format!("{} on {} (textures on the GPU: plastic, metal, glass, emitters, mirrors)", self.name(tp), self.name(mat))));
            }
        }
        let i = self.mats.len() as u32;
        self.mats.push(r);
        self.mat_ix.insert(key, i);
        Ok(i)
    }
}

/// Check the render settings the kernels implement.
pub fn check_params(rd: &Renderer) -> Result<(), GpuError> {
    let p = &rd.params;
    // -aa > 0 with -ab > 0: the cache is built in passes on the host (amb_passes.rs), the GPU traces
    if p.me.iter().any(|&x| x != 0.0) || p.ma.iter().any(|&x| x != 0.0) { return Err(GpuError::Unsupported("participating media (-me/-ma)".into())); }
    if !p.amb_list.is_empty() { return Err(GpuError::Unsupported("-ae/-ai ambient lists".into())); }
    if p.ss > 1.5 { return Err(GpuError::Unsupported(format!("-ss {} (one specular sample per lobe on the GPU)", p.ss))); }
    // antimatter (antimatter.wgsl) and virtual sources through mirrors (m_mirror.wgsl) are
    // rendered; prisms relay sources too (refused as materials)
    Ok(())
}

/// A number per modifier.
type ModIndex = HashMap<u32, u32>;

/// Antimatter's clip bits (each modifier some antimatter lists, at most 32) and counters
/// (each antimatter with a non-void first modifier, at most 4): antimatter.wgsl.
fn antimatter_sets(rd: &Renderer) -> Result<(ModIndex, ModIndex), GpuError> {
    let (mut bits, mut counters) = (HashMap::new(), HashMap::new());
    for (m, md) in rd.mods.mods.iter().enumerate() {
        let Some(md) = md else { continue };
        let ModKind::Antimatter { clip, shade } = &md.kind else { continue };
        for &c in clip {
            let n = bits.len() as u32;
            bits.entry(c).or_insert(n);
        }
        if *shade != NONE {
            let n = counters.len() as u32;
            counters.insert(m as u32, n);
        }
    }
    if bits.len() > 32 { return Err(GpuError::Unsupported(format!("antimatter clipping {} modifiers (32 on the GPU)", bits.len()))); }
    if counters.len() > 4 { return Err(GpuError::Unsupported(format!("{} antimatter materials with a shading modifier (4 on the GPU)", counters.len()))); }
    Ok((bits, counters))
}

/// Pack geometry, materials, patterns and sources for the path tracer.
pub fn pack_render(rd: &Renderer) -> Result<Packed, GpuError> {
    check_params(rd)?;
    let world = &rd.world;
    let mut pk = pack_geometry(world)?;
    let virt = rd.sources.list.iter().any(|s| s.flags & SVIRTUAL != 0);
    let (clip_bit, am_counter) = antimatter_sets(rd)?;
    let mut mb = MatBuilder { rd, centre: pk.centre, mats: Vec::new(), pats: Vec::new(), pargs: Vec::new(), funcs: PatFuncs::default(),
        mat_ix: HashMap::new(), feat: pk.feat, clip_bit, am_counter, virt };
    // used modifiers
    let mut used: Vec<u32> = Vec::new();
    for g in &world.geoms {
        for s in &g.surfaces { if s.kind() != SurfKind::Instance { used.push(s.modifier); } }
        for i in &g.instances { used.push(i.modifier); }
    }
    for s in &rd.sources.list {
        if let Some(m) = world.objects[s.obj as usize].modifier { used.push(m as u32); }
    }
    for &d in &world.distant {
        if let Some(m) = world.objects[d as usize].modifier { used.push(m as u32); }
    }
    used.sort_unstable();
    used.dedup();
    for &m in &used {
        if m == NONE { continue; }
        let gm = mb.resolve(m)?;
        let w = &mut pk.data[(pk.off.modmap + m) as usize];
        *w = (*w & 0xff00_0000) | (gm & 0xffffff);
    }
    // sources
    let mut src = Vec::new();
    for s in &rd.sources.list {
        if s.flags & SCYL != 0 { return Err(GpuError::Unsupported("cylinder light sources".into())); }
        let om = world.objects[s.obj as usize].modifier.map(|m| m as u32).unwrap_or(NONE);
        let gm = mb.resolve(om)?;
        let mut r = [0u32; SRCW];
        let distant = s.flags & SDISTANT != 0;
        let sh = if distant { DVec3::ZERO } else { pk.centre };
        r[0] = s.flags;
        r[1] = s.obj;
        // (a virtual source's surface is its mirror's, distant or not)
        r[2] = if (distant && s.flags & SVIRTUAL == 0) || s.surf == usize::MAX { NONE } else { pk.surf_base[0] + s.surf as u32 };
        r[3] = gm;
        let put = |r: &mut [u32; SRCW], at: usize, v: DVec3| { r[at] = fb(v.x); r[at + 1] = fb(v.y); r[at + 2] = fb(v.z); };
        put(&mut r, 4, s.sloc - sh);
        put(&mut r, 7, s.snorm);
        put(&mut r, 10, s.ss[0]);
        put(&mut r, 13, s.ss[1]);
        put(&mut r, 16, s.ss[2]);
        r[19] = fb(s.ss2);
        r[20] = fb(s.srad);
        r[21] = fb(s.prox);
        let mk = rd.mods.get(s.mat).map(|m| &m.kind);
        r[22] = match mk { Some(ModKind::Illum { alt, .. }) => !matches!(alt, Alt::Mod(_)) as u32, Some(_) => 0, None => 1 };
        r[23] = matches!(rd.mods.get(s.mat).map(|m| m.otype), Some(ObjType::Illum) | Some(ObjType::Glow)) as u32;
        r[24] = om;
        // spotlight cone (source.rs `Spot`): siz, aim (a direction), flen, and aim as the
        // point spotout_distant takes for distant sources (rebased like positions)
        if let Some(sp) = &s.spot {
            r[0] |= SSPOT;
            r[25] = fb(sp.siz);
            put(&mut r, 26, sp.aim);
            r[29] = fb(sp.flen);
            put(&mut r, 30, sp.aim - pk.centre);
        }
        // a virtual source: the source it relays (its mirror is `surf`, its material `mat`)
        if s.flags & SVIRTUAL != 0 {
            mb.feat.virt = true;
            if s.vnext < 0 || s.vnext as usize >= rd.sources.list.len() { return Err(GpuError::Unsupported("a virtual source without the source it relays".into())); }
            if gm == NONE || mb.mats[gm as usize][0] != 13 {
                return Err(GpuError::Unsupported(format!("virtual source relayed by {} (on the GPU: mirrors)", mb.name(om))));
            }
            let mut depth = 0;
            let mut v = s;
            while v.flags & SVIRTUAL != 0 { depth += 1; v = &rd.sources.list[v.vnext as usize]; }
            if depth > 8 { return Err(GpuError::Unsupported("virtual sources more than 8 mirrors deep".into())); }
            r[33] = s.vnext as u32;
        }
        // each raytexture call site inlines every generated function: keep only those needed
        if gm != NONE && mb.mats[gm as usize][1] != NONE && s.flags & SSKIP == 0 { mb.feat.calpat_src = true; }
        src.push(r);
    }
    let mut d = std::mem::take(&mut pk.data);
    pk.off.mat = d.len() as u32;
    for m in &mb.mats { d.extend_from_slice(m); }
    pk.off.pat = d.len() as u32;
    for p in &mb.pats { d.extend_from_slice(p); }
    pk.off.src = d.len() as u32;
    for s in &src { d.extend_from_slice(s); }
    pk.off.parg = d.len() as u32;
    d.extend_from_slice(&mb.pargs);
    pk.off.clip = d.len() as u32;
    if mb.feat.amat {
        // per modifier: clip bit, counter mask (antimatter.wgsl)
        let mut tab = vec![0u32; 2 * world.objects.len()];
        for (&m, &bit) in &mb.clip_bit { tab[2 * m as usize] = 1 << bit; }
        for (&a, &k) in &mb.am_counter {
            if let Some(ModKind::Antimatter { clip, .. }) = rd.mods.get(a).map(|m| &m.kind) {
                for &c in clip { tab[2 * c as usize + 1] |= 1 << k; }
            }
        }
        d.extend_from_slice(&tab);
    }
    d.push(0);
    // materials that may transmit shadow rays (plastic/metal with trans, glass, dielectric)
    let transmits = |m: &[u32; 16]| match m[0] { 1 => m[2] & 2 != 0, 2 | 3 => true, _ => false };
    mb.feat.calpat_shadow = mb.mats.iter().any(|m| m[1] != NONE && transmits(m));
    // the pattern and texture sets each raytexture call site reaches (pattern record word 0;
    // word 7 says which switch: PK_FUNC pat_value, PK_TEX tex_value)
    let sets_of = |mats: &mut dyn Iterator<Item = &[u32; 16]>| -> SiteSets {
        let mut k = SiteSets::default();
        for m in mats {
            if m[1] == NONE { continue; }
            for pi in m[1]..m[1] + m[3] {
                let p = &mb.pats[pi as usize];
                if p[7] == PK_FUNC { k.0.insert(p[0]); } else if p[7] == PK_TEX { k.1.insert(p[0]); }
            }
        }
        k
    };
    let src_sets = sets_of(&mut src.iter().filter(|r| r[3] != NONE && r[0] & SSKIP == 0).map(|r| &mb.mats[r[3] as usize]));
    let shadow_sets = sets_of(&mut mb.mats.iter().filter(|m| transmits(m)));
    pk.calpat = mb.funcs.module(rd, mb.feat.calpat_src.then_some(&src_sets), mb.feat.calpat_shadow.then_some(&shadow_sets))?;
    pk.data = d;
    pk.nsrc = src.len() as u32;
    pk.feat = mb.feat;
    Ok(pk)
}
