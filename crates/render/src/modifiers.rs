//! Compiled modifiers: every material, pattern, texture and mixture of the
//! world turned into a typed record with its arguments checked and its
//! functions compiled, plus the link to the next modifier in its chain.

use crate::color::Color;
use crate::func::ModFunc;
use candela_cal::CalLibrary;
use candela_geom::{World, FLAG_MATERIAL, FLAG_TRANSPARENT, NONE};
use candela_scene::{ObjType, Object, RayPath, SceneError, TypeClass, Xform};
use glam::DVec3;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use crate::p_text::Font;
use crate::p_pict::PictData;
use std::sync::Arc;

/// plastic, metal, trans.
#[derive(Clone, Debug)]
pub struct NormalMat {
    pub color: Color,
    pub spec: f64,
    pub rough: f64,
    pub metal: bool,
    /// trans: (transmissivity, transmitted specular fraction).
    pub trans: Option<(f64, f64)>,
}

/// A data array read from a file (for *data types), shared.
pub type Data = Arc<candela_cal::data::DataArray>;

/// What a modifier does.
#[derive(Clone, Debug)]
pub enum ModKind {
    Normal(NormalMat),
    Glass { color: Color, rindex: f64 },
    Dielectric { color: Color, rindex: f64 },
    Interface { c1: Color, n1: f64, c2: Color, n2: f64 },
    Mirror { color: Color, alt: Alt },
    Light { color: Color },
    Illum { color: Color, alt: Alt },
    Glow { color: Color, maxrad: f64 },
    Spot { color: Color, siz: f64, aim: DVec3, flen: f64 },
    Antimatter { clip: Vec<u32>, shade: u32 },
    Brightfunc(ModFunc),
    Colorfunc(ModFunc),
    /// brightdata/colordata: one data array per channel (1 or 3), coordinate expressions.
    Datapat { data: Vec<Data>, f: ModFunc, ndim: usize },
    Texfunc(ModFunc),
    Mixfunc { fore: u32, back: u32, f: ModFunc },
    /// plastic2, metal2, trans2.
    Aniso(Box<crate::m_aniso::AnisoMat>),
    /// ashik2.
    Ashik(Box<crate::m_ashik::AshikMat>),
    /// plasfunc, metfunc, transfunc, plasdata, metdata, transdata.
    Brdf2(Box<crate::m_brdf::Brdf2Mat>),
    /// BRTDfunc.
    Brtd(Box<crate::m_brdf::BrtdMat>),
    /// brighttext, colortext, mixtext.
    Text(Box<crate::p_text::TextPat>),
    /// colorpict.
    Pict(Box<crate::p_pict::PictPat>),
    /// mixpict.
    MixPict(Box<crate::p_pict::MixPict>),
    /// texdata: three data arrays, coordinate expressions, three 3-argument functions.
    Texdata(Box<crate::p_mxdata::TexData>),
    /// mixdata: modifiers, data array, coordinate expressions, 1-argument function.
    Mixdata(Box<crate::p_mxdata::MixData>),
    /// mist: a participating-medium boundary.
    Mist(Box<crate::m_mist::MistMat>),
    /// WGMDfunc.
    Wgmd(Box<crate::m_wgmd::WgmdMat>),
    /// prism1, prism2.
    Prism(Box<crate::m_direct::PrismMat>),
    /// A modifier that cannot be used: not supported, or its arguments are
    /// wrong (the message; an error only if a surface uses it).
    Unsupported(String),
}

/// Alternate material for illum/mirror: none, void (transparent), or a modifier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Alt {
    None,
    Void,
    Mod(u32),
}

/// One compiled modifier.
#[derive(Clone, Debug)]
pub struct Modifier {
    pub kind: ModKind,
    /// Next modifier in the chain (this object's own modifier), NONE for void.
    pub omod: u32,
    /// The object's type after alias resolution.
    pub otype: ObjType,
}

impl Modifier {
    /// True for a material (something that shades), as opposed to patterns etc.
    pub fn is_material(&self) -> bool { self.otype.class() == TypeClass::Material }
    /// Radiance's `istransp`.
    pub fn is_transparent(&self) -> bool {
        if let ModKind::Brtd(b) = &self.kind { return b.transp; }
        if let ModKind::Wgmd(w) = &self.kind { return !w.ts_zero; }
        matches!(self.otype, ObjType::Trans | ObjType::Trans2 | ObjType::Dielectric | ObjType::Interface
            | ObjType::Mist | ObjType::Glass | ObjType::ABSDF)
    }
}

/// All modifiers, indexed by global object number (geometry entries are `None`).
pub struct Modifiers {
    pub mods: Vec<Option<Modifier>>,
}

fn oerr(o: &Object, msg: impl std::fmt::Display) -> SceneError {
    SceneError::at(&o.loc, format!("{}: {}", o.describe(), msg))
}

/// Find modifier `name` defined before object `before` (Radiance's `lastmod`).
pub fn lastmod(objects: &[Object], before: usize, name: &str) -> Option<usize> {
    objects[..before].iter().rposition(|o| o.name == name && !o.otype.is_geometry())
}

struct Ctx<'a> {
    world: &'a World,
    cal: &'a mut CalLibrary,
    raypath: &'a RayPath,
    /// Loaded fonts, pictures and data files by name (Radiance loads each once).
    fonts: HashMap<String, Arc<Font>>,
    picts: HashMap<String, Arc<PictData>>,
    datas: HashMap<String, Data>,
}

impl<'a> Ctx<'a> {
    fn funcfile(&mut self, o: &Object, name: &str) -> Result<Option<PathBuf>, SceneError> {
        if name == "." { return Ok(None); }
        let p = self.raypath.find(name).ok_or_else(|| oerr(o, format!("cannot find function file \"{name}\"")))?;
        self.cal.load_file(&p).map_err(|e| oerr(o, e))?;
        Ok(Some(p))
    }

    /// Compile `exprs` (string args by index) with function file at `ff`, transform from `xf_from`.
    fn modfunc(&mut self, o: &Object, ff: usize, exprs: &[usize], xf_from: usize) -> Result<ModFunc, SceneError> {
        if o.sargs.len() <= ff { return Err(oerr(o, "too few string arguments")); }
        let file = self.funcfile(o, &o.sargs[ff])?;
        let mut ex = Vec::new();
        for &i in exprs {
            let e = self.cal.compile(&o.sargs[i], file.as_deref()).map_err(|e| oerr(o, e))?;
            ex.push(e);
        }
        let mut i = xf_from.max(ff + 1);
        while i < o.sargs.len() && !is_xf_opt(&o.sargs[i]) { i += 1; }
        let (bxp, fxp) = if i >= o.sargs.len() { (None, None) } else {
            let words: Vec<&str> = o.sargs[i..].iter().map(|s| s.as_str()).collect();
            let (f, used) = Xform::parse(&words).map_err(|e| oerr(o, format!("bad transform: {e}")))?;
            if used != words.len() { return Err(oerr(o, "bad transform")); }
            let mut f = f;
            f.sca = f.sca.abs();
            let mut b = f.inverse();
            b.sca = b.sca.abs();
            (Some(b), Some(f))
        };
        Ok(ModFunc { exprs: ex, bxp, fxp, fargs: o.fargs.clone() })
    }
}

fn is_xf_opt(s: &str) -> bool {
    matches!(s, "-t" | "-rx" | "-ry" | "-rz" | "-s" | "-mx" | "-my" | "-mz" | "-i")
}

fn col3(a: &[f64]) -> Color { DVec3::new(a[0], a[1], a[2]) }

impl Modifiers {
    /// Compile every modifier of the world; `cal` must already hold rayinit.cal
    /// and command-line definitions. Sets the world's tie-breaking flags.
    pub fn compile(world: &mut World, cal: &mut CalLibrary, raypath: &RayPath) -> Result<Modifiers, SceneError> {
        let n = world.objects.len();
        let mut mods: Vec<Option<Modifier>> = vec![None; n];
        {
            let mut ctx = Ctx { world, cal, raypath, fonts: HashMap::new(), picts: HashMap::new(), datas: HashMap::new() };
            for id in 0..n {
                let o = &ctx.world.objects[id];
                if o.otype.is_geometry() { continue; }
                let omod = o.modifier.map(|m| m as u32).unwrap_or(NONE);
                // alias: take the (resolved) target's type and args, keep our modifier
                let src_id = if o.otype == ObjType::Alias { resolve_alias(&ctx.world.objects, id) } else { id };
                let src = ctx.world.objects[src_id].clone();
                let kind = compile_one(&mut ctx, &src, src_id)?;
                mods[id] = Some(Modifier { kind, omod, otype: src.otype });
            }
        }
        for (id, m) in mods.iter().enumerate() {
            if let Some(m) = m {
                let mut f = 0u8;
                if let Some(mat) = find_material_from(&mods, id as u32) {
                    f |= FLAG_MATERIAL;
                    if mods[mat as usize].as_ref().map(|m| m.is_transparent()).unwrap_or(false) { f |= FLAG_TRANSPARENT; }
                }
                let _ = m;
                world.set_flags(id, f);
            }
        }
        let mods = Modifiers { mods };
        mods.check_used(world)?;
        Ok(mods)
    }

    /// Fail if any surface's chain reaches an unsupported modifier.
    fn check_used(&self, world: &World) -> Result<(), SceneError> {
        let mut checked = vec![false; self.mods.len()];
        for g in &world.geoms {
            for s in &g.surfaces {
                let mut m = s.modifier;
                let mut guard = 0;
                while m != NONE && guard < 1000 {
                    if checked[m as usize] { break; }
                    checked[m as usize] = true;
                    let Some(md) = &self.mods[m as usize] else { break };
                    if let ModKind::Unsupported(why) = &md.kind {
                        let o = &world.objects[m as usize];
                        return Err(oerr(o, why));
                    }
                    let mut next = vec![md.omod];
                    match &md.kind {
                        ModKind::Mixfunc { fore, back, .. } => { next.push(*fore); next.push(*back); }
                        ModKind::MixPict(p) => { next.push(p.fore); next.push(p.back); }
                        ModKind::Mixdata(p) => { next.push(p.fore); next.push(p.back); }
                        ModKind::Text(p) => if let crate::p_text::TextKind::Mix { fore, back } = p.kind { next.push(fore); next.push(back); },
                        ModKind::Illum { alt: Alt::Mod(a), .. } | ModKind::Mirror { alt: Alt::Mod(a), .. } => next.push(*a),
                        ModKind::Antimatter { shade, .. } => next.push(*shade),
                        _ => {}
                    }
                    for &x in &next[1..] {
                        if x != NONE && !checked[x as usize] {
                            if let Some(Modifier { kind: ModKind::Unsupported(why), .. }) = &self.mods[x as usize] {
                                return Err(oerr(&world.objects[x as usize], why));
                            }
                        }
                    }
                    m = next[0];
                    guard += 1;
                }
            }
        }
        Ok(())
    }

    /// The modifier record of a global object.
    #[inline]
    pub fn get(&self, id: u32) -> Option<&Modifier> { self.mods.get(id as usize).and_then(|m| m.as_ref()) }

    /// First material in the chain starting at `id` (`findmaterial`).
    pub fn find_material(&self, id: u32) -> Option<u32> { find_material_from(&self.mods, id) }
}

fn find_material_from(mods: &[Option<Modifier>], mut id: u32) -> Option<u32> {
    let mut guard = 0;
    while id != NONE && guard < 1000 {
        let m = mods.get(id as usize)?.as_ref()?;
        if m.is_material() { return Some(id); }
        id = m.omod;
        guard += 1;
    }
    None
}

fn resolve_alias(objects: &[Object], mut id: usize) -> usize {
    let mut guard = 0;
    while let Some(t) = objects[id].alias_of {
        id = t;
        guard += 1;
        if guard > 1000 { break; }
    }
    id
}

fn compile_one(ctx: &mut Ctx, o: &Object, id: usize) -> Result<ModKind, SceneError> {
    use ObjType::*;
    let a = &o.fargs;
    let objs = &ctx.world.objects;
    let named = |name: &str| -> Result<u32, SceneError> {
        if name == "void" { return Ok(NONE); }
        lastmod(objs, id, name).map(|x| x as u32).ok_or_else(|| oerr(o, format!("undefined modifier \"{name}\"")))
    };
    let alt = |o: &Object| -> Result<Alt, SceneError> {
        if o.sargs.is_empty() { Ok(Alt::None) } else if o.sargs[0] == "void" { Ok(Alt::Void) } else {
            lastmod(objs, id, &o.sargs[0]).map(|x| Alt::Mod(x as u32)).ok_or_else(|| oerr(o, format!("undefined alternate material \"{}\"", o.sargs[0])))
        }
    };
    Ok(match o.otype {
        Plastic | Metal => ModKind::Normal(NormalMat { color: col3(a), spec: a[3], rough: a[4], metal: o.otype == Metal, trans: None }),
        Trans => ModKind::Normal(NormalMat { color: col3(a), spec: a[3], rough: a[4], metal: false, trans: Some((a[5], a[6])) }),
        Glass => ModKind::Glass { color: col3(a), rindex: if a.len() > 3 { a[3] } else { 1.52 } },
        Dielectric => ModKind::Dielectric { color: col3(a), rindex: a[3] + a[4] / 500.0 },
        Interface => ModKind::Interface { c1: col3(a), n1: a[3], c2: col3(&a[4..]), n2: a[7] },
        Mirror => ModKind::Mirror { color: col3(a), alt: alt(o)? },
        Light => ModKind::Light { color: col3(a) },
        Illum => ModKind::Illum { color: col3(a), alt: alt(o)? },
        Glow => ModKind::Glow { color: col3(a), maxrad: a[3] },
        Spotlight => {
            if a[3] <= FTINY_ANGLE { return Err(oerr(o, "zero angle")); }
            let siz = 2.0 * std::f64::consts::PI * (1.0 - (std::f64::consts::PI / 180.0 / 2.0 * a[3]).cos());
            let aimv = DVec3::new(a[4], a[5], a[6]);
            let flen = aimv.length();
            if flen == 0.0 { return Err(oerr(o, "zero focus vector")); }
            ModKind::Spot { color: col3(a), siz, aim: aimv / flen, flen }
        }
        Antimatter => {
            let mut clip = Vec::new();
            for s in &o.sargs {
                if s == "void" { continue; }
                clip.push(named(s)?);
            }
            let shade = if o.sargs.is_empty() { NONE } else { named(&o.sargs[0])? };
            ModKind::Antimatter { clip, shade }
        }
        Brightfunc => ModKind::Brightfunc(ctx.modfunc(o, 1, &[0], 2)?),
        Colorfunc => ModKind::Colorfunc(ctx.modfunc(o, 3, &[0, 1, 2], 4)?),
        Texfunc => ModKind::Texfunc(ctx.modfunc(o, 3, &[0, 1, 2], 4)?),
        Mixfunc => {
            if o.sargs.len() < 4 { return Err(oerr(o, "too few string arguments")); }
            let fore = named(&o.sargs[0])?;
            let back = named(&o.sargs[1])?;
            ModKind::Mixfunc { fore, back, f: ctx.modfunc(o, 3, &[2], 4)? }
        }
        Brightdata | Colordata => {
            // brightdata: func datafile funcfile x1..xn [xf]; colordata: rf gf bf rfile gfile bfile funcfile x1..xn
            let (nch, ff) = if o.otype == Brightdata { (1, 2) } else { (3, 6) };
            if o.sargs.len() <= ff { return Err(oerr(o, "too few string arguments")); }
            let mut data = Vec::new();
            for c in 0..nch {
                let dname = &o.sargs[nch + c];
                let p = ctx.raypath.find(dname).ok_or_else(|| oerr(o, format!("cannot find data file \"{dname}\"")))?;
                let d = candela_cal::data::DataArray::read(&p).map_err(|e| oerr(o, e))?;
                data.push(Arc::new(d));
            }
            let ndim = data[0].ndims();
            if o.sargs.len() < ff + 1 + ndim { return Err(oerr(o, "too few string arguments for data dimensions")); }
            // expressions: the nch filter functions are function names applied later; we
            // compile the coordinate expressions, then the filter calls as expressions
            let mut idx: Vec<usize> = (ff + 1..ff + 1 + ndim).collect();
            let _ = &mut idx;
            let f = ctx.modfunc(o, ff, &idx, ff + 1 + ndim)?;
            let mut f = f;
            // filter functions: compiled as "fname(v)"-style calls need the value; we compile
            // them as names and apply through data_filter at evaluation time
            for c in 0..nch {
                let file = if o.sargs[ff] == "." { None } else { ctx.raypath.find(&o.sargs[ff]) };
                let e = ctx.cal.compile_function(&o.sargs[c], 1, file.as_deref()).map_err(|e| oerr(o, e))?;
                f.exprs.push(e);
            }
            ModKind::Datapat { data, f, ndim }
        }
        Plasfunc | Metfunc | Transfunc | BRTDfunc | Plasdata | Metdata | Transdata
        | Plastic2 | Metal2 | Trans2 | Ashik2 | Brighttext | Colortext | Mixtext
        | Colorpict | Mixpict | Texdata | Mixdata => match compile_more(ctx, o, id) {
            Ok(k) => k,
            Err(msg) => ModKind::Unsupported(msg),
        },
        WGMDfunc => {
            if o.sargs.len() < 13 || a.len() < 9 { return Err(oerr(o, "bad number of arguments")); }
            let f = ctx.modfunc(o, 12, &[1, 2, 3, 5, 6, 7, 9, 10, 11], 13)?;
            let main_name = match o.modifier { Some(m) => ctx.world.objects[m].name.clone(), None => "void".to_string() };
            let wmod = |name: &str| -> crate::m_wgmd::WMod {
                use crate::m_wgmd::WMod;
                if name == "inherit" || name == main_name { WMod::Main }
                else if name == "void" { WMod::Void }
                else { match lastmod(&ctx.world.objects, id, name) { Some(m) => WMod::Mod(m as u32), None => WMod::Unknown(name.to_string()) } }
            };
            ModKind::Wgmd(Box::new(crate::m_wgmd::WgmdMat {
                rs_mod: wmod(&o.sargs[0]), ts_mod: wmod(&o.sargs[4]), td_mod: wmod(&o.sargs[8]),
                ts_zero: o.sargs[5] == "0",
                rdf_front: col3(a), rdf_back: col3(&a[3..]), tdf: col3(&a[6..]), f,
            }))
        }
        BSDF | ABSDF => ModKind::Unsupported(format!("material type {} (XML BSDF) is not supported yet", o.otype.name())),
        Mist => {
            let a = &o.fargs;
            if a.len() > 7 { return Err(oerr(o, "bad arguments")); }
            if o.sargs.len() > crate::m_mist::MAXSLIST { return Err(oerr(o, "too many sources in list")); }
            ModKind::Mist(Box::new(crate::m_mist::MistMat {
                ext: (a.len() > 2).then(|| col3(a)),
                albedo: (a.len() > 5).then(|| col3(&a[3..])),
                gecc: (a.len() > 6).then(|| a[6]),
                names: o.sargs.clone(),
                slist: Vec::new(),
            }))
        }
        Prism1 | Prism2 => {
            // coef1 dx1 dy1 dz1 [coef2 dx2 dy2 dz2] funcfile transform..
            let nproj = if o.otype == Prism1 { 1 } else { 2 };
            let ff = 4 * nproj;
            let ex: Vec<usize> = (0..ff).collect();
            let f = ctx.modfunc(o, ff, &ex, ff + 1)?;
            ModKind::Prism(Box::new(crate::m_direct::PrismMat { f, nproj }))
        }
        Spectrum | Specfile | Specfunc | Specdata | Specpict => ModKind::Unsupported(format!("spectral type {} is not supported", o.otype.name())),
        _ => ModKind::Unsupported(format!("type {} cannot be used as a modifier", o.otype.name())),
    })
}

const FTINY_ANGLE: f64 = 1e-7;

/// Strip the "type \"name\": " prefix `oerr` adds, for deferred messages.
fn unprefix(o: &Object, e: SceneError) -> String {
    let m = match e { SceneError::At { msg, .. } => msg, other => other.to_string() };
    let pre = format!("{}: ", o.describe());
    m.strip_prefix(&pre).map(|s| s.to_string()).unwrap_or(m)
}

impl<'a> Ctx<'a> {
    /// Compile calls of functions `sargs[i]` with `nargs` arguments each, in
    /// the context of function file `sargs[ff]` (Radiance's `funvalue`).
    fn funcalls(&mut self, o: &Object, ff: usize, calls: &[(usize, usize)]) -> Result<Vec<candela_cal::Expr>, String> {
        if o.sargs.len() <= ff { return Err("too few string arguments".into()); }
        let file = self.funcfile(o, &o.sargs[ff]).map_err(|e| unprefix(o, e))?;
        let mut v = Vec::new();
        for &(i, n) in calls {
            let name = o.sargs.get(i).ok_or("too few string arguments")?;
            v.push(self.cal.compile_function(name, n, file.as_deref()).map_err(|e| e.to_string())?);
        }
        Ok(v)
    }

    fn data(&mut self, name: &str) -> Result<Data, String> {
        if let Some(d) = self.datas.get(name) { return Ok(d.clone()); }
        let p = self.raypath.find(name).ok_or_else(|| format!("cannot find data file \"{name}\""))?;
        let d = Arc::new(candela_cal::data::DataArray::read(&p).map_err(|e| e.to_string())?);
        self.datas.insert(name.to_string(), d.clone());
        Ok(d)
    }

    fn pict(&mut self, name: &str) -> Result<Arc<PictData>, String> {
        if let Some(d) = self.picts.get(name) { return Ok(d.clone()); }
        let p = self.raypath.find(name).ok_or_else(|| format!("cannot find picture file \"{name}\""))?;
        let d = Arc::new(PictData::read(&p)?);
        self.picts.insert(name.to_string(), d.clone());
        Ok(d)
    }

    fn font(&mut self, name: &str) -> Result<Arc<Font>, String> {
        if let Some(f) = self.fonts.get(name) { return Ok(f.clone()); }
        let p = self.raypath.find(name).ok_or_else(|| format!("font load error (cannot find font file \"{name}\")"))?;
        let f = Arc::new(Font::read(&p).map_err(|e| format!("font load error ({e})"))?);
        self.fonts.insert(name.to_string(), f.clone());
        Ok(f)
    }

    /// `fundefined`: parameters of function `name` seen from function file
    /// `file` (the file's own definitions, then rayinit.cal); 3 if unknown.
    fn arity(&self, name: &str, file: Option<&Path>) -> usize {
        let mut texts = Vec::new();
        if let Some(f) = file { texts.push(f.to_path_buf()); }
        if let Some(p) = self.raypath.find("rayinit.cal") { texts.push(p); }
        for p in texts {
            if let Ok(t) = std::fs::read(&p) {
                if let Some(n) = crate::p_pict::def_arity(&String::from_utf8_lossy(&t), name) { return n; }
            }
        }
        3
    }

    /// Resolve a modifier named by a mixture (`lastmod`; "void" = none).
    fn modname(&self, id: usize, name: &str) -> Result<u32, String> {
        if name == "void" { return Ok(NONE); }
        lastmod(&self.world.objects, id, name).map(|x| x as u32).ok_or_else(|| format!("undefined modifier \"{name}\""))
    }
}

/// Compile the material and pattern types added after the first renderer
/// (anisotropic, BRDF, text, picture, data mixtures). Errors are returned as
/// messages, reported only if a surface uses the modifier (as Radiance
/// reports them only when a ray hits it).
fn compile_more(ctx: &mut Ctx, o: &Object, id: usize) -> Result<ModKind, String> {
    use ObjType::*;
    let a = &o.fargs;
    let ns = o.sargs.len();
    Ok(match o.otype {
        Plastic2 | Metal2 | Trans2 => {
            let nf = if o.otype == Trans2 { 8 } else { 6 };
            if a.len() != nf { return Err("bad number of real arguments".into()); }
            if a[4] <= FTINY || a[5] <= FTINY { return Err("roughness too small".into()); }
            let f = ctx.modfunc(o, 3, &[0, 1, 2], 4).map_err(|e| unprefix(o, e))?;
            ModKind::Aniso(Box::new(crate::m_aniso::AnisoMat {
                color: col3(a), spec: a[3], urough: a[4], vrough: a[5], metal: o.otype == Metal2,
                trans: if o.otype == Trans2 { Some((a[6], a[7])) } else { None }, f,
            }))
        }
        Ashik2 => {
            if a.len() != 8 { return Err("bad number of real arguments".into()); }
            let f = ctx.modfunc(o, 3, &[0, 1, 2], 4).map_err(|e| unprefix(o, e))?;
            ModKind::Ashik(Box::new(crate::m_ashik::AshikMat {
                color: col3(a), scolor: col3(&a[3..]), upow: a[6], vpow: a[7], f,
            }))
        }
        Plasfunc | Metfunc | Transfunc | Plasdata | Metdata | Transdata => {
            let hasdata = matches!(o.otype, Plasdata | Metdata | Transdata);
            let istrans = matches!(o.otype, Transfunc | Transdata);
            if ns < if hasdata { 4 } else { 2 } || a.len() < if istrans { 6 } else { 4 } {
                return Err("bad # arguments".into());
            }
            let ff = if hasdata { 2 } else { 1 };
            let f = ctx.modfunc(o, ff, &[], ff + 1).map_err(|e| unprefix(o, e))?;
            let (func, data) = if hasdata {
                let d = ctx.data(&o.sargs[1])?;
                let nd = d.ndims();
                if ns < 3 + nd { return Err("too few string arguments for data dimensions".into()); }
                let mut calls = vec![(0usize, 5usize)];
                for i in 0..nd { calls.push((3 + i, 4)); }
                let mut ex = ctx.funcalls(o, ff, &calls)?;
                let func = ex.remove(0);
                (func, Some((d, ex)))
            } else {
                let mut ex = ctx.funcalls(o, ff, &[(0, 4)])?;
                (ex.remove(0), None)
            };
            ModKind::Brdf2(Box::new(crate::m_brdf::Brdf2Mat {
                color: col3(a), spec: a[3], trans: if istrans { Some((a[4], a[5])) } else { None },
                metal: matches!(o.otype, Metfunc | Metdata), func, data, f,
            }))
        }
        BRTDfunc => {
            if ns < 10 || a.len() < 9 { return Err("bad # arguments".into()); }
            let f = ctx.modfunc(o, 9, &[0, 1, 2, 3, 4, 5], 10).map_err(|e| unprefix(o, e))?;
            let sa = &o.sargs;
            let mut brtd: [Option<candela_cal::Expr>; 3] = [None, None, None];
            let mut same = [0usize, 1, 2];
            for i in 0..3 {
                let s = &sa[6 + i];
                if s == "0" { continue; }
                if let Some(j) = (0..i).find(|&j| sa[6 + j] == *s) { same[i] = j; continue; }
                brtd[i] = Some(ctx.funcalls(o, 9, &[(6 + i, 4)])?.remove(0));
            }
            let transp = sa[3] != "0" || sa[4] != "0" || sa[5] != "0";
            ModKind::Brtd(Box::new(crate::m_brdf::BrtdMat {
                rdf: [col3(a), col3(&a[3..])], tdf: col3(&a[6..]), f, brtd, same,
                direct_always: !sa[6].starts_with('0'), transp,
            }))
        }
        Brighttext | Colortext | Mixtext => {
            let (fndx, tndx) = if o.otype == Mixtext { (2, 3) } else { (0, 1) };
            let sndx = match o.otype { Brighttext => 11, Colortext => 15, _ => 9 };
            if ns < tndx + 1 || a.len() < sndx { return Err("bad # arguments".into()); }
            let lines = if ns - tndx > 1 {
                vec![o.sargs[tndx + 1..].join(" ").into_bytes()]
            } else {
                let name = &o.sargs[tndx];
                let p = ctx.raypath.find(name).ok_or_else(|| format!("cannot find text file \"{name}\""))?;
                let data = std::fs::read(&p).map_err(|_| format!("cannot open text file \"{}\"", p.display()))?;
                crate::p_text::text_file_lines(&data)
            };
            let font = ctx.font(&o.sargs[fndx])?;
            let text = Arc::new(crate::p_text::Text::new(a, sndx, font, lines)?);
            let kind = match o.otype {
                Brighttext => crate::p_text::TextKind::Bright { fg: a[9], bg: a[10] },
                Colortext => crate::p_text::TextKind::Color { fg: col3(&a[9..]), bg: col3(&a[12..]) },
                _ => crate::p_text::TextKind::Mix { fore: ctx.modname(id, &o.sargs[0])?, back: ctx.modname(id, &o.sargs[1])? },
            };
            ModKind::Text(Box::new(crate::p_text::TextPat { kind, text }))
        }
        Colorpict => {
            if ns < 7 { return Err("bad # arguments".into()); }
            let f = ctx.modfunc(o, 4, &[5, 6], 7).map_err(|e| unprefix(o, e))?;
            let pict = ctx.pict(&o.sargs[3])?;
            let file = if o.sargs[4] == "." { None } else { ctx.raypath.find(&o.sargs[4]) };
            let mut one_arg = [false; 3];
            for (i, x) in one_arg.iter_mut().enumerate().skip(1) { *x = ctx.arity(&o.sargs[i], file.as_deref()) < 3; }
            let calls: Vec<(usize, usize)> = (0..3).map(|i| (i, if one_arg[i] { 1 } else { 3 })).collect();
            let ex = ctx.funcalls(o, 4, &calls)?;
            let funcs = [ex[0].clone(), ex[1].clone(), ex[2].clone()];
            ModKind::Pict(Box::new(crate::p_pict::PictPat { pict, f, funcs, one_arg }))
        }
        Mixpict => {
            if ns < 7 { return Err("bad # arguments".into()); }
            let fore = ctx.modname(id, &o.sargs[0])?;
            let back = ctx.modname(id, &o.sargs[1])?;
            let f = ctx.modfunc(o, 4, &[5, 6], 7).map_err(|e| unprefix(o, e))?;
            let pict = ctx.pict(&o.sargs[3])?;
            let func = ctx.funcalls(o, 4, &[(2, 3)])?.remove(0);
            ModKind::MixPict(Box::new(crate::p_pict::MixPict { fore, back, pict, f, func }))
        }
        Texdata => {
            if ns < 8 { return Err("bad # arguments".into()); }
            let d0 = ctx.data(&o.sargs[3])?;
            let nv = d0.ndims();
            let d1 = ctx.data(&o.sargs[4])?;
            let d2 = ctx.data(&o.sargs[5])?;
            if d1.ndims() != nv || d2.ndims() != nv { return Err("dimension error".into()); }
            if ns < 7 + nv { return Err("too few string arguments".into()); }
            let idx: Vec<usize> = (7..7 + nv).collect();
            let f = ctx.modfunc(o, 6, &idx, 7 + nv).map_err(|e| unprefix(o, e))?;
            let ex = ctx.funcalls(o, 6, &[(0, 3), (1, 3), (2, 3)])?;
            ModKind::Texdata(Box::new(crate::p_mxdata::TexData { data: [d0, d1, d2], f, funcs: [ex[0].clone(), ex[1].clone(), ex[2].clone()] }))
        }
        Mixdata => {
            if ns < 6 { return Err("bad # arguments".into()); }
            let fore = ctx.modname(id, &o.sargs[0])?;
            let back = ctx.modname(id, &o.sargs[1])?;
            let data = ctx.data(&o.sargs[3])?;
            let nd = data.ndims();
            if ns < 5 + nd { return Err("too few string arguments".into()); }
            let idx: Vec<usize> = (5..5 + nd).collect();
            let f = ctx.modfunc(o, 4, &idx, 5 + nd).map_err(|e| unprefix(o, e))?;
            let func = ctx.funcalls(o, 4, &[(2, 1)])?.remove(0);
            ModKind::Mixdata(Box::new(crate::p_mxdata::MixData { fore, back, data, f, func }))
        }
        _ => return Err(format!("type {} cannot be used as a modifier", o.otype.name())),
    })
}

const FTINY: f64 = 1e-7;
