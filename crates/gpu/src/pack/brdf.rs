//! Packing of the BRDF-function materials (plasfunc, metfunc, transfunc and the
//! *data types: m_brdf.rs `m_brdf2`) and of mixtext (p_text.rs), kept apart from
//! the rest of pack.rs. Kernel side: `wgsl/m_brdf.wgsl`, `wgsl/mixtext.wgsl`.
//!
//! BRDF2 material record (type 10): flags 2 (metal | trans << 1), color 4..6,
//! spec 7, trans 8, tspec 9 (transfunc's fractions), function record 12 (a
//! pattern-layout record: real arguments and transform of the material's
//! `ModFunc`; word 0 the `brdf_value` case).
//!
//! mixtext material record (type 11): fore part 12, back part 13 (GPU materials,
//! NONE = void), text block 14 (first word in the OFF_PARG section):
//! 0..2 anchor - C, 3..5 anchor (instanced surfaces: local frame), 6..8 right,
//! 9..11 down, 12 x scale (255, or mwidth + 255|spacing|), 13 line count, 14 font
//! block, then per line 3 words (width, spacing entries, first entry); an entry is
//! 2 words (spacing, character code). Font block: 256 glyphs x 3 words (extent
//! `left | right << 8 | top << 16 | bottom << 24`, vertex count, first vertex),
//! then the vertices, one word each (`x | y << 8`). Absent glyphs are all zero.

use super::{fb, MatBuilder, PatFuncs};
use crate::GpuError;
use candela_geom::NONE;
use candela_render::m_brdf::Brdf2Mat;
use candela_render::p_text::{TextKind, TextPat};

/// GPU material type of plasfunc/metfunc/transfunc/*data (`M_BRDF2` in m_brdf.wgsl).
pub const M_BRDF2: u32 = 10;
/// GPU material type of mixtext (`M_MIXTEXT` in mixtext.wgsl).
pub const M_MIXTEXT: u32 = 11;

/// A BRDF function set: the function and, for the *data types, (array number,
/// coordinate functions).
type BrdfSet = (u32, Option<(u32, Vec<u32>)>);

/// The scene's BRDF function sets (one `brdf_value` case each) and fonts.
#[derive(Default)]
pub(super) struct BrdfFuncs {
    sets: Vec<BrdfSet>,
    /// Fonts already packed: (Arc address, first word in OFF_PARG).
    fonts: Vec<(usize, u32)>,
}

impl MatBuilder<'_> {
    /// The record words of a plasfunc/metfunc/transfunc/plasdata/metdata/transdata
    /// material `mat` (see the module documentation).
    pub(super) fn brdf2(&mut self, mat: u32, b: &Brdf2Mat, r: &mut [u32; 16]) -> Result<(), GpuError> {
        self.feat.brdf = true;
        let o = &self.rd.world.objects[mat as usize];
        let hasdata = b.data.is_some();
        let ff = if hasdata { 2 } else { 1 };
        let file = o.sargs.get(ff).cloned().unwrap_or_default();
        let fname = o.sargs.first().cloned().unwrap_or_default();
        let nargs = b.f.fargs.len();
        let func = self.function_kind(mat, &file, &fname, &b.func, nargs, Some(nargs))?;
        let data = match &b.data {
            None => None,
            Some((d, coords)) => {
                if d.dims.iter().any(|dm| dm.p.is_some()) {
                    return Err(GpuError::Unsupported(format!("{}: data file with explicit (uneven) coordinates", self.name(mat))));
                }
                if d.dims.iter().any(|dm| dm.ne < 2) {
                    return Err(GpuError::Unsupported(format!("{}: data file with a one-point dimension", self.name(mat))));
                }
                let mut cs = Vec::new();
                for (k, e) in coords.iter().enumerate() {
                    let src = o.sargs.get(3 + k).cloned().unwrap_or_default();
                    cs.push(self.function_kind(mat, &file, &src, e, nargs, Some(nargs))?);
                }
                let arr = match self.funcs.arrays.iter().position(|(a, _)| std::sync::Arc::ptr_eq(a, d)) {
                    Some(i) => i as u32,
                    None => {
                        let base = self.pargs.len();
                        for &v in &d.data { self.pargs.push(v.to_bits()); }
                        self.funcs.arrays.push((d.clone(), base));
                        self.funcs.arrays.len() as u32 - 1
                    }
                };
                Some((arr, cs))
            }
        };
        let set = (func, data);
        let sets = &mut self.funcs.brdf.sets;
        let si = match sets.iter().position(|s| *s == set) {
            Some(i) => i as u32,
            None => { sets.push(set); sets.len() as u32 - 1 }
        };
        let mut rec = self.func_record_xf(mat, &b.f)?;
        rec[0] = si;
        self.pats.push(rec);
        r[0] = M_BRDF2;
        r[2] = (b.metal as u32) | ((b.trans.is_some() as u32) << 1);
        r[4] = fb(b.color.x); r[5] = fb(b.color.y); r[6] = fb(b.color.z);
        r[7] = fb(b.spec);
        if let Some((t, ts)) = b.trans { r[8] = fb(t); r[9] = fb(ts); }
        r[12] = self.pats.len() as u32 - 1;
        Ok(())
    }

    /// The record words of mixtext `mat` (see the module documentation); its parts are
    /// resolved as materials of their own chains.
    pub(super) fn mixtext(&mut self, mat: u32, tp: &TextPat, r: &mut [u32; 16]) -> Result<(), GpuError> {
        let TextKind::Mix { fore, back } = tp.kind else {
            return Err(GpuError::Unsupported(format!("{} (brighttext/colortext)", self.name(mat))));
        };
        // the parts are shaded as IT_SHADE items (mixture.wgsl) and, on the shadow
        // chain, handled as the material chosen (shadow_trans): not mixtures themselves,
        // and not dielectric (raytrace applies the ray's extinction by the hit's type)
        let mut parts = [NONE; 2];
        for (k, &pm) in [fore, back].iter().enumerate() {
            let gm = self.resolve(pm)?;
            if gm != NONE && matches!(self.mats[gm as usize][0], 3 | 9 | M_MIXTEXT) {
                return Err(GpuError::Unsupported(format!("{} with a mixture or dielectric part ({})", self.name(mat), self.name(pm))));
            }
            parts[k] = gm;
        }
        self.feat.text = true;
        let t = &tp.text;
        let font = &t.font;
        let fkey = std::sync::Arc::as_ptr(font) as usize;
        let fbase = match self.funcs.brdf.fonts.iter().find(|f| f.0 == fkey) {
            Some(f) => f.1,
            None => {
                let base = self.pargs.len();
                self.pargs.resize(base + 3 * 256, 0);
                for (c, g) in font.glyphs.iter().enumerate().take(256) {
                    let Some(g) = g else { continue };
                    let first = self.pargs.len() as u32;
                    for v in &g.verts { self.pargs.push(v[0] as u32 | ((v[1] as u32) << 8)); }
                    let w = base + 3 * c;
                    self.pargs[w] = g.left as u32 | ((g.right as u32) << 8) | ((g.top as u32) << 16) | ((g.bottom as u32) << 24);
                    self.pargs[w + 1] = g.verts.len() as u32;
                    self.pargs[w + 2] = first;
                }
                self.funcs.brdf.fonts.push((fkey, base as u32));
                base as u32
            }
        };
        let tb = self.pargs.len();
        let c = self.centre;
        let mut w: Vec<u32> = Vec::new();
        for v in [t.anchor - c, t.anchor, t.right, t.down] { w.push(fb(v.x)); w.push(fb(v.y)); w.push(fb(v.z)); }
        let xs = match t.spacing { Some(s) => font.mwidth as f64 + 255.0 * s.abs(), None => 255.0 };
        w.push(fb(xs));
        w.push(t.lines.len() as u32);
        w.push(fbase);
        w.push(0);
        let lines_at = tb + w.len();
        let mut entries_at = lines_at + 3 * t.lines.len();
        let mut ent: Vec<u32> = Vec::new();
        for l in &t.lines {
            w.push(l.width as u32);
            w.push(l.spc.len() as u32);
            w.push(entries_at as u32);
            for (i, &s) in l.spc.iter().enumerate() {
                ent.push(s as u32);
                ent.push(l.text.get(i).copied().unwrap_or(0) as u32);
            }
            entries_at += 2 * l.spc.len();
        }
        self.pargs.extend_from_slice(&w);
        self.pargs.extend_from_slice(&ent);
        r[0] = M_MIXTEXT;
        r[12] = parts[0];
        r[13] = parts[1];
        r[14] = tb as u32;
        Ok(())
    }
}

impl PatFuncs {
    /// `brdf_value(bs, env, l0, l1, l2, om)`: the BRDF function of set `bs` for light
    /// direction `l` (function space) and solid angle `om`; for a data set the
    /// coordinate functions, the interpolated value, then the function with it first
    /// (m_brdf.rs `dirbrdf`). y = 0 if an evaluation fails, else 1.
    pub(super) fn brdf_module(&self, s: &mut String) {
        if self.brdf.sets.is_empty() { return; }
        let call = |f: u32, args: &[&str]| -> String {
            let n = self.params[f as usize];
            let mut a: Vec<String> = args.iter().take(n).map(|x| x.to_string()).collect();
            while a.len() < n { a.push("0.0".into()); }
            if a.is_empty() { format!("{}(env)", self.items[f as usize].0) } else { format!("{}(env, {})", self.items[f as usize].0, a.join(", ")) }
        };
        s.push_str("\n/// The BRDF function of set `bs` (m_brdf.rs `dirbrdf`); y = 0 if an evaluation fails.\n");
        s.push_str("fn brdf_value(bs: u32, env: ptr<function, CalEnv>, l0: f32, l1: f32, l2: f32, om: f32) -> vec2f {\n    switch bs {\n");
        let l = ["l0", "l1", "l2", "om"];
        for (i, (func, data)) in self.brdf.sets.iter().enumerate() {
            s.push_str(&format!("        case {i}u: {{\n"));
            match data {
                None => s.push_str(&format!("            let v = {};\n", call(*func, &l))),
                Some((arr, coords)) => {
                    let mut xs = Vec::new();
                    for (k, &cf) in coords.iter().enumerate() {
                        s.push_str(&format!("            let x{k} = {};\n", call(cf, &l)));
                        s.push_str(&format!("            if ((*env).err != 0u || cal_bad(x{k})) {{ return vec2f(0.0); }}\n"));
                        xs.push(format!("x{k}"));
                    }
                    s.push_str(&format!("            let d = dat_interp{arr}({});\n", xs.join(", ")));
                    s.push_str(&format!("            let v = {};\n", call(*func, &["d", "l0", "l1", "l2", "om"])));
                }
            }
            s.push_str("            if ((*env).err != 0u || cal_bad(v)) { return vec2f(0.0); }\n            return vec2f(v, 1.0);\n        }\n");
        }
        s.push_str("        default: { return vec2f(0.0); }\n    }\n}\n");
    }
}
