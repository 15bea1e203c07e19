//! Compiled modifiers: every material, pattern, texture and mixture of the
//! world turned into a typed record with its arguments checked and its
//! functions compiled, plus the link to the next modifier in its chain.

use crate::color::Color;
use crate::func::ModFunc;
use candela_cal::CalLibrary;
use candela_geom::{World, FLAG_MATERIAL, FLAG_TRANSPARENT, NONE};
use candela_scene::{ObjType, Object, RayPath, SceneError, TypeClass, Xform};
use glam::DVec3;
use std::path::PathBuf;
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
            let mut ctx = Ctx { world, cal, raypath };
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
        Plasfunc | Metfunc | Transfunc | BRTDfunc | Plasdata | Metdata | Transdata =>
            ModKind::Unsupported(format!("material type {} is not supported yet", o.otype.name())),
        Plastic2 | Metal2 | Trans2 | Ashik2 | WGMDfunc =>
            ModKind::Unsupported(format!("material type {} is not supported yet", o.otype.name())),
        BSDF | ABSDF => ModKind::Unsupported(format!("material type {} (XML BSDF) is not supported yet", o.otype.name())),
        Mist => ModKind::Unsupported("material type mist is not supported yet".into()),
        Prism1 | Prism2 => ModKind::Unsupported(format!("material type {} is not supported yet", o.otype.name())),
        Colorpict | Mixpict => ModKind::Unsupported(format!("pattern type {} is not supported yet", o.otype.name())),
        Brighttext | Colortext | Mixtext => ModKind::Unsupported(format!("text pattern type {} is not supported yet", o.otype.name())),
        Texdata | Mixdata => ModKind::Unsupported(format!("type {} is not supported yet", o.otype.name())),
        Spectrum | Specfile | Specfunc | Specdata | Specpict => ModKind::Unsupported(format!("spectral type {} is not supported", o.otype.name())),
        _ => ModKind::Unsupported(format!("type {} cannot be used as a modifier", o.otype.name())),
    })
}

const FTINY_ANGLE: f64 = 1e-7;
