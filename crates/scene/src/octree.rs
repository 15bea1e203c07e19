//! Reader for `oconv` octree files: header, cube, scene file list, and the
//! frozen binary scene (`readoct.c`, `portio.c`, `sceneio.c`).
//!
//! Every failure is a [`SceneError`] naming the file; truncated or damaged
//! files never panic, and no allocation is sized from a count before the
//! file is known to hold that many bytes.

use crate::object::Loc;
use crate::types::ObjType;
use crate::{Object, Result, SceneError};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// The scene cube an octree encloses (origin corner and edge length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cube {
    pub org: [f64; 3],
    pub size: f64,
}

/// What an octree file holds.
#[derive(Clone, Debug)]
pub struct Octree {
    /// Header lines other than `#?RADIANCE` and `FORMAT=` (copied into renderers' headers).
    pub header: Vec<String>,
    pub cube: Cube,
    /// Scene file names to re-read (non-frozen octree); empty when frozen.
    pub files: Vec<String>,
    /// Object count stored in the octree.
    pub nobjects: usize,
    /// The objects of a frozen octree (`oconv -f`), `None` otherwise.
    pub objects: Option<Vec<Object>>,
}

/// Radiance's `OCTMAGIC`: the 2-byte format number is this plus the object size.
pub const OCTMAGIC: i64 = 283;
/// Largest object index size Radiance accepts (`MAXOBJSIZ`).
pub const MAXOBJSIZ: i64 = 8;

/// True if the file starts like a Radiance octree.
pub fn is_octree(path: &Path) -> bool {
    use std::io::Read;
    let mut buf = [0u8; 512];
    let Ok(mut f) = std::fs::File::open(path) else { return false };
    let n = f.read(&mut buf).unwrap_or(0);
    let s = String::from_utf8_lossy(&buf[..n]);
    s.starts_with("#?RADIANCE") && s.contains("FORMAT=Radiance_octree")
}

/// Read an octree file (the tree itself is skipped; only the cube and scene matter).
pub fn read_octree(path: &Path) -> Result<Octree> {
    let name = path.display().to_string();
    let data = std::fs::read(path).map_err(|e| SceneError::Open {
        what: "octree file", path: name.clone(), reason: e.to_string() })?;
    read_octree_bytes(&data, &name)
}

/// Read an octree from memory; `name` is used in error messages and as the
/// file of the objects' [`Loc`].
pub fn read_octree_bytes(data: &[u8], name: &str) -> Result<Octree> {
    let mut r = Bin::new(data, name, "truncated octree");
    let header = r.header("Radiance_octree", "not an octree")?;
    let objsize = r.int(2)? - OCTMAGIC;
    if objsize <= 0 || objsize > MAXOBJSIZ {
        return Err(r.err("incompatible octree format"));
    }
    let objsize = objsize as usize;
    let cube = r.cube()?;
    let mut files = Vec::new();
    loop {
        let s = r.string()?;
        if s.is_empty() { break; }
        files.push(s);
    }
    let n = r.int(objsize)?;
    if n < 0 || n > i64::from(u32::MAX) {
        return Err(r.err("bad object count"));
    }
    let nobjects = n as usize;
    r.skip_tree(objsize, "octree")?;
    let objects = if files.is_empty() {
        let objs = r.scene(objsize, None)?;
        if objs.len() != nobjects {
            return Err(r.err(format!("object count mismatch ({} in header, {} stored)", nobjects, objs.len())));
        }
        Some(objs)
    } else {
        None
    };
    Ok(Octree { header, cube, files, nobjects, objects })
}

/// Bounds-checked big-endian reader over a whole file (Radiance's `portio.c`).
pub(crate) struct Bin<'a> {
    b: &'a [u8],
    pub(crate) pos: usize,
    name: &'a str,
    /// Message for running off the end ("truncated octree", "truncated mesh file").
    trunc: &'static str,
}

impl<'a> Bin<'a> {
    pub(crate) fn new(b: &'a [u8], name: &'a str, trunc: &'static str) -> Self {
        Bin { b, pos: 0, name, trunc }
    }
    pub(crate) fn err(&self, msg: impl Into<String>) -> SceneError {
        SceneError::at(self.name, msg)
    }
    pub(crate) fn remaining(&self) -> usize { self.b.len() - self.pos }
    pub(crate) fn byte(&mut self) -> Result<u8> {
        let c = *self.b.get(self.pos).ok_or_else(|| self.err(self.trunc))?;
        self.pos += 1;
        Ok(c)
    }
    pub(crate) fn skip(&mut self, n: usize) -> Result<()> {
        if n > self.remaining() { return Err(self.err(self.trunc)); }
        self.pos += n;
        Ok(())
    }
    /// A `siz`-byte big-endian integer, sign-extended (`getint`); `siz` is 1..=8.
    pub(crate) fn int(&mut self, siz: usize) -> Result<i64> {
        if siz > self.remaining() { return Err(self.err(self.trunc)); }
        let s = &self.b[self.pos..self.pos + siz];
        self.pos += siz;
        let mut r: i64 = if s.first().is_some_and(|c| c & 0x80 != 0) { -1 } else { 0 };
        for &c in s { r = r.wrapping_shl(8) | i64::from(c); }
        Ok(r)
    }
    /// A 4-byte unsigned integer.
    pub(crate) fn u32(&mut self) -> Result<u32> {
        Ok(self.int(4)? as u32)
    }
    /// A portable real (`getflt`): 4-byte mantissa, 1-byte exponent.
    pub(crate) fn flt(&mut self) -> Result<f64> {
        let m = self.int(4)?;
        let e = self.int(1)?;
        if m == 0 { return Ok(0.0); }
        let d = (m as f64 + 0.5 - if m < 0 { 1.0 } else { 0.0 }) * (1.0 / 2147483647.0);
        Ok(d * 2f64.powi(e as i32))
    }
    /// A NUL-terminated string (lossy UTF-8).
    pub(crate) fn string(&mut self) -> Result<String> {
        let rest = &self.b[self.pos..];
        let n = rest.iter().position(|&c| c == 0).ok_or_else(|| self.err(self.trunc))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }
    /// The text header (`checkheader`): lines up to an empty line. Returns the
    /// lines other than `#?RADIANCE...` and `FORMAT=`; errors with `notfmt` if
    /// there is no header or its format is not `fmt`.
    pub(crate) fn header(&mut self, fmt: &str, notfmt: &str) -> Result<Vec<String>> {
        let first = *self.b.first().ok_or_else(|| self.err(notfmt))?;
        if !(first.is_ascii_graphic() || first == b' ') {
            return Err(self.err(notfmt));
        }
        let mut lines = Vec::new();
        let mut format: Option<String> = None;
        let mut lineno = 0;
        loop {
            let rest = &self.b[self.pos..];
            let Some(n) = rest.iter().position(|&c| c == b'\n') else {
                return Err(self.err(notfmt));
            };
            let line = &rest[..n];
            self.pos += n + 1;
            if line.is_empty() || line == b"\r" { break; }
            let s = String::from_utf8_lossy(line).into_owned();
            if let Some(v) = s.strip_prefix("FORMAT=") {
                format = Some(v.trim().to_string());
            } else if !(lineno == 0 && s.starts_with("#?")) {
                lines.push(s);
            }
            lineno += 1;
        }
        match format {
            Some(f) if f != fmt => Err(self.err(format!("{notfmt} (format is \"{f}\")"))),
            None if !self.b.starts_with(b"#?") => Err(self.err(notfmt)),
            _ => Ok(lines),
        }
    }
    /// Four ASCII reals: cube origin and size (`atof`).
    pub(crate) fn cube(&mut self) -> Result<Cube> {
        let mut v = [0.0; 4];
        for x in v.iter_mut() {
            let s = self.string()?;
            *x = s.trim().parse::<f64>().ok().filter(|x| x.is_finite())
                .ok_or_else(|| self.err(format!("bad cube boundary \"{}\"", s.escape_debug())))?;
        }
        Ok(Cube { org: [v[0], v[1], v[2]], size: v[3] })
    }
    /// Skip a pre-order tree (`skiptree`), iteratively (no recursion on garbage).
    pub(crate) fn skip_tree(&mut self, objsize: usize, what: &str) -> Result<()> {
        let mut pending: usize = 1;
        while pending > 0 {
            let c = self.b.get(self.pos).copied()
                .ok_or_else(|| self.err(format!("truncated {what}")))?;
            self.pos += 1;
            match c {
                0 => pending -= 1,
                1 => {
                    let n = self.int(objsize)?;
                    let bytes = usize::try_from(n).ok().and_then(|n| n.checked_mul(objsize))
                        .ok_or_else(|| self.err(format!("bad set in {what}")))?;
                    self.skip(bytes)?;
                    pending -= 1;
                }
                2 => pending += 7,
                _ => return Err(self.err(format!("damaged {what}"))),
            }
        }
        Ok(())
    }
    /// The binary scene (`readscene`): type table, then objects until the
    /// terminator. Modifier numbers are relative to the first object read.
    /// `max` bounds the number of objects (`None`: unlimited).
    pub(crate) fn scene(&mut self, objsize: usize, max: Option<usize>) -> Result<Vec<Object>> {
        let mut types: Vec<(String, Option<ObjType>)> = Vec::new();
        loop {
            let s = self.string()?;
            if s.is_empty() { break; }
            if types.len() >= 256 {
                return Err(self.err("too many object types"));
            }
            let t = ObjType::from_name(&s);
            types.push((s, t));
        }
        let file: Arc<str> = Arc::from(self.name);
        let mut objs: Vec<Object> = Vec::new();
        // most recent modifier (non-geometry object) of each name, for aliases
        let mut mods: HashMap<String, usize> = HashMap::new();
        loop {
            let ti = self.int(1)?;
            if ti == -1 { break; }
            let idx = objs.len();
            if max.is_some_and(|m| idx >= m) {
                return Err(self.err("too many objects"));
            }
            let (tname, otype) = usize::try_from(ti).ok().and_then(|i| types.get(i)).cloned()
                .ok_or_else(|| self.err(format!("reference to unknown type (index {ti}) in object {idx}")))?;
            let otype = otype.ok_or_else(|| self.err(format!("unknown object type \"{}\" in object {idx}", tname.escape_debug())))?;
            let m = self.int(objsize)?;
            let modifier = if m == -1 {
                None
            } else {
                let Some(mi) = usize::try_from(m).ok().filter(|&mi| mi < idx) else {
                    return Err(self.err(format!("bad modifier number {m} in object {idx}")));
                };
                if objs[mi].otype.is_geometry() {
                    return Err(self.err(format!("object {idx}: modifier {} is not a modifier", objs[mi].describe())));
                }
                Some(mi)
            };
            let name = self.string()?;
            let ns = self.int(2)?;
            let ns = usize::try_from(ns).map_err(|_| self.err(format!("bad string argument count {ns} in object {idx}")))?;
            // each string takes at least its NUL byte
            if ns > self.remaining() { return Err(self.err(self.trunc)); }
            let mut sargs = Vec::with_capacity(ns);
            for _ in 0..ns { sargs.push(self.string()?); }
            let nf = self.int(2)?;
            let nf = usize::try_from(nf).map_err(|_| self.err(format!("bad real argument count {nf} in object {idx}")))?;
            if nf.saturating_mul(5) > self.remaining() { return Err(self.err(self.trunc)); }
            let mut fargs = Vec::with_capacity(nf);
            for _ in 0..nf { fargs.push(self.flt()?); }
            let loc = Loc { file: file.clone(), line: 0 };
            let obj = if otype == ObjType::Alias {
                if !fargs.is_empty() || sargs.len() > 1 {
                    return Err(self.err(format!("bad arguments for alias \"{}\"", name.escape_debug())));
                }
                if sargs.is_empty() {
                    // pass-through alias: the stored modifier is the reference itself
                    let Some(target) = modifier else {
                        return Err(self.err(format!("alias \"{}\" without reference", name.escape_debug())));
                    };
                    Object {
                        otype, modifier: objs[target].modifier, sargs: vec![objs[target].name.clone()],
                        fargs, alias_of: Some(target), loc, name,
                    }
                } else {
                    let Some(&target) = mods.get(&sargs[0]) else {
                        return Err(self.err(format!("bad reference \"{}\" for alias \"{}\"", sargs[0].escape_debug(), name.escape_debug())));
                    };
                    Object { otype, modifier, sargs, fargs, alias_of: Some(target), loc, name }
                }
            } else {
                let o = Object { otype, name, modifier, sargs, fargs, alias_of: None, loc };
                crate::parse::check_args(&o).map_err(|e| self.err(format!("object {idx}: {e}")))?;
                o
            };
            if !obj.otype.is_geometry() {
                mods.insert(obj.name.clone(), idx);
            }
            objs.push(obj);
        }
        Ok(objs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn put_flt(out: &mut Vec<u8>, f: f64) {
        // Radiance's putflt
        if f == 0.0 { out.extend([0, 0, 0, 0, 0]); return; }
        let e = f.abs().log2().floor() as i32 + 1;
        let m = (f / 2f64.powi(e) * 2147483647.0) as i32;
        out.extend(m.to_be_bytes());
        out.push(e as i8 as u8);
    }

    fn frozen(objs: &[u8]) -> Vec<u8> {
        let mut d = b"#?RADIANCE\noconv -f x\nFORMAT=Radiance_octree\n\n".to_vec();
        d.extend([0x01, 0x1f]);
        for s in ["-1", "-1", "-1", "2", ""] { d.extend(s.as_bytes()); d.push(0); }
        d.extend(2u32.to_be_bytes()); // nobjects
        d.extend([2, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0]); // tree
        for t in crate::types::TYPE_NAMES { d.extend(t.as_bytes()); d.push(0); }
        d.push(0);
        d.extend(objs);
        d
    }

    #[test]
    fn reads_frozen_scene() {
        let mut o = Vec::new();
        o.push(ObjType::Plastic as u8);
        o.extend((-1i32).to_be_bytes());
        o.extend(b"red\0");
        o.extend([0, 0, 0, 5]);
        for f in [0.5, 0.25, -0.1, 0.0, 0.0] { put_flt(&mut o, f); }
        o.push(ObjType::Sphere as u8);
        o.extend(0i32.to_be_bytes());
        o.extend(b"ball\0");
        o.extend([0, 0, 0, 4]);
        for f in [1.0, 2.0, 3.0, 0.5] { put_flt(&mut o, f); }
        o.push(0xff);
        let d = frozen(&o);
        let oct = read_octree_bytes(&d, "t.oct").unwrap();
        assert_eq!(oct.header, vec!["oconv -f x".to_string()]);
        assert_eq!(oct.cube, Cube { org: [-1.0; 3], size: 2.0 });
        let objs = oct.objects.unwrap();
        assert_eq!(objs.len(), 2);
        assert_eq!(objs[1].modifier, Some(0));
        assert_eq!(objs[1].name, "ball");
        for (a, b) in objs[0].fargs.iter().zip([0.5, 0.25, -0.1, 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-9, "{a} {b}");
        }
        // every truncation is an error, never a panic
        for n in 0..d.len() {
            assert!(read_octree_bytes(&d[..n], "t.oct").is_err(), "len {n}");
        }
    }

    #[test]
    fn rejects_non_octrees() {
        let e = read_octree_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n", "p.hdr").unwrap_err().to_string();
        assert!(e.contains("p.hdr") && e.contains("not an octree"), "{e}");
        assert!(read_octree_bytes(b"", "e").is_err());
        assert!(read_octree_bytes(b"\x00\x01", "e").is_err());
    }

    #[test]
    fn deep_tree_does_not_overflow_stack() {
        let mut d = b"#?RADIANCE\nFORMAT=Radiance_octree\n\n\x01\x1f0\x000\x000\x001\x00\x00\x00\x00\x00".to_vec();
        d.extend(std::iter::repeat_n(2u8, 1_000_000));
        let e = read_octree_bytes(&d, "deep").unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
    }
}
