//! The ray tree driver (`raytrace.c`): trace, continue through clipped or
//! unshaded surfaces, shade along the modifier chain, apply textures and
//! patterns, mixtures, distant-source hits and participating media.

use crate::color::{bright, intens, mean, Color, BLACK};
use crate::func;
use crate::modifiers::{Alt, ModKind, Modifiers};
use crate::ray::*;
use crate::source::Sources;
use crate::Renderer;
use candela_geom::NONE;
use glam::DVec3;

/// Per-thread mutable state: random numbers and source statistics.
pub struct Tls {
    pub rng: crate::rng::Rng,
    /// Ambient recursion depth (Radiance's static `rdepth`).
    pub amb_depth: i32,
    /// Per-source shadow test statistics (hits, tests).
    pub src_stats: Vec<(u32, u32)>,
    /// Failed computations (non-finite values) seen.
    pub errors: u64,
    /// Ray tree depth guard.
    pub depth: u32,
    /// Count of rays traced.
    pub nrays: u64,
    /// Trace mode (`-o...t`): every evaluated ray of the tree, in the order
    /// Radiance prints them (children before their parent), with its depth.
    pub trace_out: Option<Vec<(u32, crate::Traced, [f64; 6], f64)>>,
    /// Ambient evaluations at level `defer_level` noted or replayed instead of
    /// computed (the cache built in passes, amb_passes.rs).
    pub defer: Option<crate::amb_passes::Defer>,
    pub defer_level: i32,
    /// Reusable buffers of `direct` (one per nesting level: shadow rays through
    /// transparent surfaces call it again), so it allocates nothing per call.
    pub(crate) direct_pool: Vec<crate::source::DirectBufs>,
    /// Sample buffers and sample rays of finished hemispheres (ambient.rs), reused.
    pub(crate) hemi_pool: Vec<(Vec<crate::ambient::Samp>, Box<Ray>)>,
}

impl Tls {
    /// Fresh state for one worker.
    pub fn new(nsources: usize) -> Tls {
        Tls { rng: crate::rng::Rng::for_ray(0, 0), amb_depth: 0, src_stats: vec![(1, 2); nsources], errors: 0, depth: 0, nrays: 0, trace_out: None, defer: None, defer_level: 0, direct_pool: Vec::new(), hemi_pool: Vec::new() }
    }
    /// Uniform random number.
    #[inline]
    pub fn rand(&mut self) -> f64 { self.rng.f64() }
}

impl Renderer {
    /// Spawn a child ray (`rayorigin`).
    pub fn child(&self, parent: &Ray, rt: u32, rc: Option<Color>, t: &mut Tls) -> Option<Ray> {
        let (lr, lw) = (self.params.lr, self.params.lw);
        let rng = &mut t.rng;
        let mut c = parent.child(rt, rc, lr, lw, &mut || rng.f64())?;
        if self.has_antimatter {
            if rt & RAYREFL == 0 && parent.rmod != u32::MAX {
                let mut v: Vec<(u32, bool)> = parent.trans_hits.as_deref().cloned().unwrap_or_default();
                v.push((parent.rmod, parent.rod > 0.0));
                c.trans_hits = Some(std::sync::Arc::new(v));
            } else {
                c.trans_hits = parent.trans_hits.clone();
            }
        }
        Some(c)
    }

    /// Spawn a child ray into `dst` in place (see [`Ray::child_into`]).
    pub fn child_into(&self, parent: &Ray, dst: &mut Ray, rt: u32, rc: Option<Color>, t: &mut Tls) -> bool {
        let (lr, lw) = (self.params.lr, self.params.lw);
        let rng = &mut t.rng;
        if !parent.child_into(dst, rt, rc, lr, lw, &mut || rng.f64()) { return false; }
        if self.has_antimatter {
            if rt & RAYREFL == 0 && parent.rmod != u32::MAX {
                let mut v: Vec<(u32, bool)> = parent.trans_hits.as_deref().cloned().unwrap_or_default();
                v.push((parent.rmod, parent.rod > 0.0));
                dst.trans_hits = Some(std::sync::Arc::new(v));
            } else {
                dst.trans_hits = parent.trans_hits.clone();
            }
        }
        true
    }

    /// Compute a ray's value (`rayvalue`).
    pub fn rayvalue(&self, r: &mut Ray, t: &mut Tls) {
        t.nrays += 1;
        if t.depth > 256 {
            t.errors += 1;
            return;
        }
        t.depth += 1;
        match r.eval {
            Eval::Trace => {
                self.raytrace(r, t);
                if t.trace_out.is_some() { self.trace_record(r, t.depth - 1, t); }
            }
            Eval::SrcValue => self.srcvalue(r, t),
        }
        t.depth -= 1;
    }

    /// Record ray `r` for trace output at tree depth `depth`.
    pub fn trace_record(&self, r: &Ray, depth: u32, t: &mut Tls) {
        let flip = if r.rflips & 1 == 1 { -1.0 } else { 1.0 };
        let tr = crate::Traced {
            value: r.rcol, mirrored: r.mcol, dist_first: r.rot, dist_eff: r.distance(), dist_mirrored: r.rmt,
            dist_unmirrored: r.rxt, point: r.rop, normal: r.ron * flip,
            normal_pert: (if r.pert == DVec3::ZERO { r.ron } else { r.normal().0 }) * flip,
            uv: r.uv, obj: r.robj, modifier: r.rmod, failed: false,
        };
        let od = [r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z];
        if let Some(v) = &mut t.trace_out { v.push((depth, tr, od, r.weight)); }
    }

    /// Intersect the scene, filling hit fields; false if nothing was hit.
    pub fn localhit(&self, r: &mut Ray) -> bool {
        let tmax = if r.rmax > FTINY { r.rmax } else { FHUGE };
        if !self.world.intersect_into(r.org, r.dir, tmax, &mut r.hit) { return false; }
        let h = r.hit.as_ref().unwrap();
        r.rot = h.t;
        r.rop = h.point;
        r.ron = h.normal;
        r.rod = h.rod;
        r.pert = DVec3::ZERO;
        r.uv = h.uv;
        r.robj = h.obj;
        r.rmod = h.modifier;
        if let Some(sn) = h.smooth_normal {
            // Phong smoothing as a perturbation of the geometric normal
            let sn = if sn.dot(h.normal) < 0.0 { -sn } else { sn };
            r.pert = sn - h.normal;
        }
        true
    }

    /// `raytrace`: hit a local surface and shade, or a distant source, or nothing.
    pub fn raytrace(&self, r: &mut Ray, t: &mut Tls) {
        r.ron = -r.dir;
        if self.localhit(r) {
            self.raycont(r, t);
        } else if r.rmax > FTINY {
            // beyond the aft plane / -ld limit: black, no sky
            r.rot = FHUGE;
        } else if self.sources.sourcehit(self, r) {
            let m = r.rmod;
            self.rayshade(r, m, t);
        }
        self.rayparticipate(r, t);
    }

    /// `raycont`: clipped or unshaded surfaces are transmitted.
    pub fn raycont(&self, r: &mut Ray, t: &mut Tls) {
        let clipped = match &r.clipset { Some(cs) => cs.contains(&r.rmod), None => false };
        if clipped || !self.rayshade(r, r.rmod, t) {
            self.raytrans(r, t);
        }
    }

    /// `raytrans`: continue the ray unchanged past the surface.
    pub fn raytrans(&self, r: &mut Ray, t: &mut Tls) {
        let Some(mut tr) = self.child(r, TRANS, None, t) else { return };
        tr.dir = r.dir;
        self.rayvalue(&mut tr, t);
        r.mcol = tr.mcol;
        r.rcol = tr.rcol;
        r.rmt = r.rot + tr.rmt;
        r.rxt = r.rot + tr.rxt;
    }

    /// `rayshade`: walk the modifier chain until a material shades the ray.
    pub fn rayshade(&self, r: &mut Ray, mut m: u32, t: &mut Tls) -> bool {
        let tst_irrad = self.params.irradiance && (r.crtype & !(PRIMARY | TRANS)) == 0;
        r.rxt = r.rot;
        let mut guard = 0;
        while m != NONE && guard < 1000 {
            guard += 1;
            let Some(md) = self.mods.get(m) else { return false };
            if tst_irrad && md.is_material() && md.otype != candela_scene::ObjType::Antimatter {
                if md.is_transparent() {
                    self.raytrans(r, t);
                    return true;
                }
                if !md.otype.is_light() {
                    r.pcol = DVec3::ONE;
                    crate::m_normal::lambertian(self, r, t);
                    return true;
                }
            }
            if self.shade_one(m, r, t) { return true; }
            m = md.omod;
        }
        false
    }

    /// Apply the patterns and textures of a material's modifier chain (`raytexture`).
    pub fn raytexture(&self, r: &mut Ray, mut m: u32, t: &mut Tls) {
        let mut guard = 0;
        while m != NONE && guard < 1000 {
            guard += 1;
            let Some(md) = self.mods.get(m) else { return };
            if md.is_material() {
                // "conflicting material": Radiance errors; we stop applying
                t.errors += 1;
                return;
            }
            self.shade_one(m, r, t);
            m = md.omod;
        }
    }

    /// Call one modifier's function. Materials return true; patterns and
    /// textures modify the ray and return false.
    fn shade_one(&self, m: u32, r: &mut Ray, t: &mut Tls) -> bool {
        let md = self.mods.get(m).expect("modifier");
        match &md.kind {
            ModKind::Normal(nm) => crate::m_normal::m_normal(self, md.omod, nm, r, t),
            ModKind::Glass { color, rindex } => crate::m_glass::m_glass(self, md.omod, *color, *rindex, r, t),
            ModKind::Dielectric { color, rindex } => crate::m_dielectric::m_dielectric(self, md.omod, *color, *rindex, None, r, t),
            ModKind::Interface { c1, n1, c2, n2 } => crate::m_dielectric::m_dielectric(self, md.omod, *c1, *n1, Some((*c2, *n2)), r, t),
            ModKind::Mirror { color, alt } => crate::m_mirror::m_mirror(self, m, md.omod, *color, *alt, r, t),
            ModKind::Light { .. } | ModKind::Illum { .. } | ModKind::Glow { .. } | ModKind::Spot { .. } =>
                crate::m_light::m_light(self, m, md, r, t),
            ModKind::Antimatter { clip, shade } => self.m_clip(m, clip, *shade, r, t),
            ModKind::Brightfunc(f) => {
                match func::eval(&self.cal, f, 0, r) {
                    Some(v) => r.pcol *= v,
                    None => t.errors += 1,
                }
                false
            }
            ModKind::Colorfunc(f) => {
                let mut v = [0.0; 3];
                if func::eval_all(&self.cal, f, r, &mut v) { r.pcol *= DVec3::from_array(v); } else { t.errors += 1; }
                false
            }
            ModKind::Datapat { data, f, ndim } => {
                let mut v = [0.0f64; 16];
                let nex = f.exprs.len();
                if nex > 16 || !func::eval_all(&self.cal, f, r, &mut v[..nex]) { t.errors += 1; return false; }
                let coords = &v[..*ndim];
                let mut c = [1.0; 3];
                for (ch, d) in data.iter().enumerate() {
                    let dv = d.eval(coords);
                    // filter function applied through the library
                    let fi = ndim + ch;
                    let fv = if fi < nex { self.cal_call(f, fi, dv, r) } else { Some(dv) };
                    match fv { Some(x) => c[ch] = x, None => { t.errors += 1; return false; } }
                }
                if data.len() == 1 { r.pcol *= c[0]; } else { r.pcol *= DVec3::from_array(c); }
                false
            }
            ModKind::Texfunc(f) => {
                let mut v = [0.0; 3];
                if func::eval_all(&self.cal, f, r, &mut v) {
                    let mut p = DVec3::from_array(v);
                    if let Some(fx) = &f.fxp { p = DVec3::from_array(fx.vector(p.to_array())) / fx.sca; }
                    if let Some(xf) = r.hit.as_ref().and_then(|h| h.xf) { p = DVec3::from_array(xf.vector(p.to_array())) / xf.sca; }
                    r.pert += p;
                } else { t.errors += 1; }
                false
            }
            ModKind::Mixfunc { fore, back, f } => {
                let coef = match func::eval(&self.cal, f, 0, r) { Some(v) => v, None => { t.errors += 1; return false; } };
                self.raymixture(r, *fore, *back, coef, t)
            }
            ModKind::Aniso(a) => crate::m_aniso::m_aniso(self, md.omod, a, r, t),
            ModKind::Ashik(a) => crate::m_ashik::m_ashik(self, md.omod, a, r, t),
            ModKind::Brdf2(b) => crate::m_brdf::m_brdf2(self, md.omod, b, r, t),
            ModKind::Brtd(b) => crate::m_brdf::m_brtd(self, md.omod, b, r, t),
            ModKind::Text(p) => self.p_text(p, md.omod, r, t),
            ModKind::Pict(p) => self.p_pict(p, r, t),
            ModKind::MixPict(p) => self.p_mixpict(p, r, t),
            ModKind::Texdata(p) => self.p_texdata(p, r, t),
            ModKind::Mixdata(p) => self.p_mixdata(p, r, t),
            ModKind::Wgmd(w) => crate::m_wgmd::m_wgmd(self, md.omod, w, r, t),
            ModKind::Mist(mm) => crate::m_mist::m_mist(self, md.omod, mm, r, t),
            ModKind::Prism(p) => crate::m_direct::m_direct(self, p, r, t),
            ModKind::Unsupported(_) => false,
        }
    }

    /// Evaluate a data filter function (expression `i` of `f`, a function name) at `v`.
    fn cal_call(&self, f: &func::ModFunc, i: usize, v: f64, r: &Ray) -> Option<f64> {
        let env = func::RayEnv::new(f, r);
        self.cal.eval_fn(&f.exprs[i], &env, &[v]).ok().filter(|x| x.is_finite())
    }

    /// `raymixture`: shade with both modifiers and blend.
    pub fn raymixture(&self, r: &mut Ray, fore: u32, back: u32, coef: f64, t: &mut Tls) -> bool {
        let coef = coef.clamp(0.0, 1.0);
        let mut fr = r.clone();
        let mut br = r.clone();
        let (mut foremat, mut backmat) = (false, false);
        if coef > FTINY {
            fr.weight *= coef;
            fr.coef *= coef;
            foremat = self.rayshade(&mut fr, fore, t);
        }
        if coef < 1.0 - FTINY {
            br.weight *= 1.0 - coef;
            br.coef *= 1.0 - coef;
            backmat = self.rayshade(&mut br, back, t);
        }
        if backmat ^ foremat {
            if backmat && coef > FTINY { self.raytrans(&mut fr, t); }
            else if foremat && coef < 1.0 - FTINY { self.raytrans(&mut br, t); }
        }
        r.pert = fr.pert * coef + br.pert * (1.0 - coef);
        r.pcol = fr.pcol * coef + br.pcol * (1.0 - coef);
        if !foremat && !backmat { return false; }
        let fm = fr.mcol * coef;
        let bm = br.mcol * (1.0 - coef);
        r.rcol = fr.rcol * coef + br.rcol * (1.0 - coef);
        r.mcol = fm + bm;
        let (mf, mb) = (bright(fm), bright(bm));
        r.rmt = if mf > mb { fr.rmt } else { br.rmt };
        r.rxt = if bright(fr.rcol * coef) - mf > bright(br.rcol * (1.0 - coef)) - mb { fr.rxt } else { br.rxt };
        true
    }

    /// antimatter (`m_clip`): entering adds the listed modifiers to the clip
    /// set, leaving removes them; when a ray leaves a clipped object from the
    /// inside, the antimatter surface is shaded with its first modifier.
    fn m_clip(&self, _m: u32, clip: &[u32], shade: u32, r: &mut Ray, t: &mut Tls) -> bool {
        let entering = r.rod > 0.0;
        let mut set: Vec<u32> = r.clipset.as_deref().cloned().unwrap_or_default();
        for &c in clip {
            if entering {
                if !set.contains(&c) { set.push(c); }
            } else {
                set.retain(|x| *x != c);
            }
        }
        r.newcset = if set.is_empty() { None } else { Some(std::sync::Arc::new(set)) };
        if shade != NONE {
            let mut inside = 0i32;
            if let Some(th) = &r.trans_hits {
                for &(m, front) in th.iter() {
                    if clip.contains(&m) { inside += if front { 1 } else { -1 }; }
                }
            }
            if inside > 0 {
                r.flip();
                return self.rayshade(r, shade, t);
            }
        }
        self.raytrans(r, t);
        true
    }

    /// Participating medium along the ray (`rayparticipate`): Beer's-law
    /// extinction (absorption only for shadow rays), ambient in-scattering
    /// (`-av`) and the mist sources' in-scattering (`srcscatter`).
    pub fn rayparticipate(&self, r: &mut Ray, t: &mut Tls) {
        if intens(r.cext) <= 1.0 / FHUGE { return; }
        let mut e = r.cext * r.rot;
        if r.crtype & SHADOW != 0 { e *= DVec3::ONE - r.albedo; }
        let ce = DVec3::new(ext(e.x), ext(e.y), ext(e.z));
        r.rcol *= ce;
        if r.crtype & SHADOW != 0 || intens(r.albedo) <= FTINY { return; }
        let av = DVec3::from_array(self.params.av);
        r.rcol += r.albedo * av * (DVec3::ONE - ce);
        self.srcscatter(r, t);
    }

    /// Shadow-ray potential evaluation (`srcvalue`).
    pub fn srcvalue(&self, r: &mut Ray, t: &mut Tls) {
        let sn = r.rsrc;
        if sn < 0 { return; }
        let src = &self.sources.list[sn as usize];
        r.ron = -r.dir;
        let hit = if src.is_virtual() {
            self.sources.hit_source_object(self, sn as usize, r)
        } else if src.is_distant() {
            self.sources.sourcehit(self, r)
        } else {
            self.sources.hit_source_object(self, sn as usize, r)
        };
        if hit {
            let m = r.rmod;
            if !self.rayshade(r, m, t) { t.errors += 1; return; }
            self.rayparticipate(r, t);
        }
    }
}

#[inline]
fn ext(x: f64) -> f64 { if x <= FTINY { 1.0 } else if x > 92.0 { 0.0 } else { (-x).exp() } }

/// Helpers shared by materials.
pub fn scolor_mean(c: Color) -> f64 { mean(c) }

#[allow(dead_code)]
fn _unused(_: &Modifiers, _: &Sources, _: Alt) -> Color { BLACK }
