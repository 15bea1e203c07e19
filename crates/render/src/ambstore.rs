//! The irradiance cache's ambient file (`-af`), as Radiance's `ambient.c`
//! handles it: [`Renderer::open_ambfile`] is `setambient` (an existing file's
//! records are loaded into the cache first and count as computed, new ones
//! are appended; a new file gets its header at once), [`AmbSink`] is
//! `avsave`/`ambsync` (new records are appended in batches of
//! [`AMBFLUSH`], whole records only, and at [`AmbCache::sync`] or when the
//! cache is dropped). The byte format is [`candela_io::ambfile`]; this module
//! converts between it and [`AmbRecord`].
//!
//! Several processes may share one file, as Radiance's do: it is read and
//! written under `fcntl` locks ([`candela_io::flock`]), and each sync first
//! reads the records others appended since the last one (they join the cache).

use crate::ambient::{AmbCache, AmbRecord};
use crate::color::Color;
use crate::Renderer;
use candela_io::ambfile::{self, AmbVal, AMBFLUSH, RECORD_SIZE};
use candela_io::flock::{self, Lock};
use glam::DVec3;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};

/// Why an ambient file could not be used; the text follows Radiance's
/// message, without the program name and severity.
#[derive(Debug, Clone, PartialEq)]
pub enum AmbFileError {
    /// A user error (Radiance's `fatal`, exit 1): bad or incompatible file.
    Fatal(String),
    /// A system error (Radiance's `system`, exit 2): cannot open, read or write.
    System(String),
}

impl AmbFileError {
    /// The full message for program `prog` (`rtrace: fatal - ...`).
    pub fn message(&self, prog: &str) -> String {
        match self {
            AmbFileError::Fatal(m) => format!("{prog}: fatal - {m}"),
            AmbFileError::System(m) => format!("{prog}: system - {m}"),
        }
    }
    /// Radiance's exit status for it.
    pub fn exit_code(&self) -> i32 { match self { AmbFileError::Fatal(_) => 1, AmbFileError::System(_) => 2 } }
}

/// The record as Radiance stores it: floats, encoded directions.
pub fn to_file(a: &AmbRecord) -> AmbVal {
    let f2 = |v: [f64; 2]| [v[0] as f32, v[1] as f32];
    AmbVal {
        lvl: a.lvl as u8,
        weight: a.weight as f32,
        pos: a.pos.as_vec3().to_array(),
        ndir: ambfile::encode_dir(a.ndir.to_array()),
        udir: ambfile::encode_dir(a.udir.to_array()),
        rad: f2(a.rad),
        gpos: f2(a.gpos),
        gdir: f2(a.gdir),
        corral: a.corral,
        val: a.val.as_vec3().to_array(),
    }
}

/// A record read from a file, directions decoded as Radiance's lookups decode them.
pub fn from_file(v: &AmbVal) -> AmbRecord {
    let f2 = |v: [f32; 2]| [v[0] as f64, v[1] as f64];
    AmbRecord {
        pos: glam::Vec3::from_array(v.pos).as_dvec3(),
        ndir: DVec3::from_array(ambfile::decode_dir(v.ndir)),
        udir: DVec3::from_array(ambfile::decode_dir(v.udir)),
        val: Color::new(v.val[0] as f64, v.val[1] as f64, v.val[2] as f64),
        rad: f2(v.rad),
        gpos: f2(v.gpos),
        gdir: f2(v.gdir),
        lvl: v.lvl as i32,
        weight: v.weight as f64,
        corral: v.corral,
        seq: 0,
    }
}

/// The open ambient file new records go to.
pub struct AmbSink {
    file: File,
    path: String,
    pending: Vec<u8>,
    npending: usize,
    /// Where the file ended at the last sync (our records and others' up to there are in the cache).
    lastpos: u64,
    written: usize,
    /// Records other processes appended, read at syncs.
    foreign: usize,
    warnings: Vec<String>,
    error: Option<String>,
}

impl AmbSink {
    /// Queue one record; sync when [`AMBFLUSH`] are waiting. Returns the
    /// records other processes added to the file meanwhile.
    pub(crate) fn push(&mut self, bytes: &[u8; RECORD_SIZE]) -> Vec<AmbVal> {
        self.pending.extend_from_slice(bytes);
        self.npending += 1;
        if self.npending >= AMBFLUSH { self.flush() } else { Vec::new() }
    }

    /// Synchronise with the file (`ambsync`): under a lock, read the whole
    /// records other processes appended since the last sync (returned), then
    /// append ours (whole records, one `write_all`).
    pub(crate) fn flush(&mut self) -> Vec<AmbVal> {
        let mut foreign = Vec::new();
        if self.error.is_some() { self.pending.clear(); self.npending = 0; return foreign; }
        let kind = if self.npending > 0 { Lock::Write } else { Lock::Read };
        if let Err(e) = flock::lock(&self.file, kind) {
            self.error = Some(format!("cannot (un)lock ambient file: {}", strerror(&e)));
            return foreign;
        }
        let res = (|| -> std::io::Result<()> {
            let flen = self.file.seek(SeekFrom::End(0))?;
            if flen > self.lastpos {
                let mut buf = vec![0u8; (flen - self.lastpos) as usize];
                self.file.seek(SeekFrom::Start(self.lastpos))?;
                self.file.read_exact(&mut buf)?;
                let mut used = 0;
                for chunk in buf.chunks_exact(RECORD_SIZE) {
                    let v = AmbVal::decode(chunk.try_into().expect("chunk"));
                    if !v.is_ok() {
                        self.warnings.push(format!("ambient file \"{}\" corrupted near character {}", self.path, self.lastpos + used as u64));
                        break;
                    }
                    foreign.push(v);
                    used += RECORD_SIZE;
                }
                // anything after the last good record is written over (Radiance's alignment)
                self.lastpos += used as u64;
                self.file.seek(SeekFrom::Start(self.lastpos))?;
            }
            if self.npending > 0 {
                self.file.write_all(&self.pending)?;
                self.file.flush()?;
                self.lastpos += (self.npending * RECORD_SIZE) as u64;
                self.written += self.npending;
            }
            Ok(())
        })();
        if let Err(e) = res { self.error = Some(strerror(&e)); }
        let _ = flock::lock(&self.file, Lock::Unlock);
        self.foreign += foreign.len();
        self.pending.clear();
        self.npending = 0;
        foreign
    }
}

impl Drop for AmbSink {
    fn drop(&mut self) { self.flush(); }
}

fn strerror(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") { Some(i) => s[..i].to_string(), None => s }
}

impl AmbCache {
    fn set_sink(&self, file: File, path: &str, lastpos: u64) {
        *self.sink.lock() = Some(AmbSink { file, path: path.to_string(), pending: Vec::new(), npending: 0, lastpos,
            written: 0, foreign: 0, warnings: Vec::new(), error: None });
        self.saving.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    /// Write out the records not yet written (`ambsync`); the error is
    /// Radiance's "error writing to ambient file" if any write failed.
    pub fn sync(&self) -> Result<(), AmbFileError> {
        let mut s = self.sink.lock();
        let Some(s) = s.as_mut() else { return Ok(()) };
        s.flush(); // what others added is not needed any more
        match &s.error {
            Some(e) => Err(AmbFileError::System(format!("error writing to ambient file: {e}"))),
            None => Ok(()),
        }
    }
    /// Warnings from syncs since the last call (a corrupted file).
    pub fn take_warnings(&self) -> Vec<String> { self.sink.lock().as_mut().map(|s| std::mem::take(&mut s.warnings)).unwrap_or_default() }
    /// Records other processes added to the ambient file, read at syncs.
    pub fn foreign(&self) -> usize { self.sink.lock().as_ref().map(|s| s.foreign).unwrap_or(0) }
    /// Records written to the ambient file by this run so far.
    pub fn written(&self) -> usize { self.sink.lock().as_ref().map(|s| s.written).unwrap_or(0) }
    /// Records loaded from the ambient file.
    pub fn loaded(&self) -> usize { self.loaded.load(std::sync::atomic::Ordering::Relaxed) }
}

impl Renderer {
    /// The first line of a new file's header: the program and its ambient
    /// options as Radiance's `initambfile` writes them, then the scene.
    pub fn ambfile_command(&self, prog: &str, scene: &str) -> String {
        let p = &self.params;
        let g = |x: f64| candela_io::header::fmt_g(x, 6);
        format!("{prog} -av {} {} {} -aw {} -ab {} -aa {} -ad {} -as {} -ar {} -dr {} -ds {} -dt {} -dc {} -ss {} -st {} -lr {} -lw {} -cw {} {} -cs {} {scene}",
            g(p.av[0]), g(p.av[1]), g(p.av[2]), p.aw, p.ab, g(p.aa.max(0.0)), p.ad, p.as_, p.ar.max(0),
            p.dr, g(p.ds), g(p.dt), g(p.dc), g(p.ss), g(p.st), p.lr, g(p.lw),
            g(ambfile::WLPART[3]), g(ambfile::WLPART[0]), ambfile::NCOMP)
    }

    /// Open the ambient file of `-af` as Radiance's `setambient` does. With
    /// `-aa 0` it is not opened (a warning). An existing file is checked
    /// (header format, magic number), its records are loaded up to the first
    /// incomplete or inconsistent one, anything after that is cut off (a
    /// warning), and new records will be appended; a file that can only be
    /// read is loaded and left alone (a warning); a missing file is created
    /// with a header whose command line is [`Renderer::ambfile_command`].
    /// Returns the warnings.
    pub fn open_ambfile(&self, prog: &str, scene: &str) -> Result<Vec<String>, AmbFileError> {
        let mut warnings = Vec::new();
        let Some(path) = self.params.af.clone().filter(|f| !f.is_empty()) else { return Ok(warnings) };
        if self.params.aa <= crate::ray::FTINY {
            warnings.push(format!("zero ambient accuracy so \"{path}\" not opened"));
            return Ok(warnings);
        }
        let (file, readonly) = match OpenOptions::new().read(true).write(true).open(&path) {
            Ok(f) => (Some(f), false),
            Err(_) => match File::open(&path) { Ok(f) => (Some(f), true), Err(_) => (None, false) },
        };
        let lk_err = |e: std::io::Error| AmbFileError::System(format!("cannot (un)lock ambient file: {}", strerror(&e)));
        let Some(mut file) = file else {
            let mut f = OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&path)
                .map_err(|e| AmbFileError::System(format!("cannot open ambient file \"{path}\": {}", strerror(&e))))?;
            flock::lock(&f, Lock::Write).map_err(lk_err)?;
            let h = ambfile::header_bytes(&self.ambfile_command(prog, scene), "RADIANCE 6.0a", candela_io::header::now_secs());
            f.write_all(&h).and_then(|_| f.flush()).map_err(|e| AmbFileError::System(format!("error writing to ambient file: {}", strerror(&e))))?;
            flock::lock(&f, Lock::Unlock).map_err(lk_err)?;
            self.ambcache.set_sink(f, &path, h.len() as u64);
            return Ok(warnings);
        };
        // loaded under a lock, so that no other process writes meanwhile
        flock::lock(&file, if readonly { Lock::Read } else { Lock::Write }).map_err(lk_err)?;
        let res = self.load_ambfile(&mut file, &path, readonly, &mut warnings);
        flock::lock(&file, Lock::Unlock).map_err(lk_err)?;
        if let Some(lastpos) = res? { self.ambcache.set_sink(file, &path, lastpos); }
        Ok(warnings)
    }

    /// Load an open ambient file's records into the cache; returns where new
    /// records go (None for a read-only file).
    fn load_ambfile(&self, file: &mut File, path: &str, readonly: bool, warnings: &mut Vec<String>) -> Result<Option<u64>, AmbFileError> {
        let rd_err = |e: std::io::Error| AmbFileError::System(format!("cannot read ambient file \"{path}\": {}", strerror(&e)));
        let mut data = Vec::new();
        // a file another process has just created may not have its header yet: Radiance retries twice
        for attempt in 0..3 {
            data.clear();
            file.seek(SeekFrom::Start(0)).map_err(rd_err)?;
            file.read_to_end(&mut data).map_err(rd_err)?;
            if !data.is_empty() || attempt == 2 { break; }
            let _ = flock::lock(file, Lock::Unlock);
            std::thread::sleep(std::time::Duration::from_secs(2));
            let _ = flock::lock(file, if readonly { Lock::Read } else { Lock::Write });
        }
        let bad = || AmbFileError::Fatal("bad/incompatible ambient file".into());
        let mut cur = std::io::Cursor::new(&data[..]);
        let hdr = candela_io::header::read_header(&mut cur).map_err(|_| bad())?;
        let hc = ambfile::check_header(&hdr.lines).map_err(|_| bad())?;
        if hc.ncomp != ambfile::NCOMP {
            return Err(AmbFileError::Fatal(format!("ambient file \"{path}\" has {} colour samples; candela reads only {}", hc.ncomp, ambfile::NCOMP)));
        }
        if let Some(w) = hc.wlsplit {
            if w.iter().zip(&ambfile::WLPART).any(|(a, b)| (a - b).abs() > 1e-6) {
                warnings.push("different ambient file wavelength sampling (values taken as RGB)".into());
            }
        }
        let start = cur.position() as usize + 2;
        if data.len() < start || u16::from_be_bytes([data[start - 2], data[start - 1]]) != ambfile::AMBMAGIC { return Err(bad()); }
        let mut n = 0usize;
        for chunk in data[start..].chunks_exact(RECORD_SIZE) {
            let v = AmbVal::decode(chunk.try_into().expect("chunk"));
            if !v.is_ok() { break; }
            self.avinsert(from_file(&v), false);
            n += 1;
        }
        self.ambcache.loaded.store(n, std::sync::atomic::Ordering::Relaxed);
        if readonly {
            warnings.push(format!("loaded {n} values from read-only ambient file"));
            return Ok(None);
        }
        let lastpos = start + n * RECORD_SIZE;
        if data.len() != lastpos {
            warnings.push(format!("ignoring last {} values in ambient file (corrupted)", (data.len() - lastpos) / RECORD_SIZE));
            file.set_len(lastpos as u64).map_err(rd_err)?;
        }
        file.seek(SeekFrom::Start(lastpos as u64)).map_err(rd_err)?;
        Ok(Some(lastpos as u64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec() -> AmbRecord {
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        let u = n.cross(DVec3::X).normalize();
        AmbRecord { pos: DVec3::new(1.25, -3.5, 0.0625), ndir: n, udir: u, val: Color::new(0.41, 0.42, 0.47),
            rad: [0.05, 0.08], gpos: [0.6, -1.2], gdir: [-0.07, 0.25], lvl: 2, weight: 0.25, corral: 0xf00f, seq: 0 }
    }

    /// candela's record -> file bytes -> candela's record keeps everything
    /// to the precision of the format (float, direction codes, RGBE).
    #[test]
    fn record_round_trip_through_bytes() {
        let a = rec();
        let b = from_file(&AmbVal::decode(&to_file(&a).encode()));
        assert!((b.pos - a.pos).length() < 1e-6);
        assert!(b.ndir.angle_between(a.ndir).to_degrees() < 0.006);
        assert!(b.udir.angle_between(a.udir).to_degrees() < 0.006);
        assert!(((b.val - a.val) / a.val).abs().max_element() < 1.0 / 128.0, "{:?} {:?}", b.val, a.val);
        for i in 0..2 {
            assert!((b.rad[i] - a.rad[i]).abs() < 1e-7 && (b.gpos[i] - a.gpos[i]).abs() < 1e-6 && (b.gdir[i] - a.gdir[i]).abs() < 1e-6);
        }
        assert_eq!((b.lvl, b.corral), (a.lvl, a.corral));
        assert!((b.weight - a.weight).abs() < 1e-7);
        assert!(to_file(&a).is_ok());
    }

    #[test]
    fn error_messages_and_codes() {
        let e = AmbFileError::System("cannot open ambient file \"x\": No such file or directory".into());
        assert_eq!(e.message("rtrace"), "rtrace: system - cannot open ambient file \"x\": No such file or directory");
        assert_eq!(e.exit_code(), 2);
        assert_eq!(AmbFileError::Fatal("bad/incompatible ambient file".into()).exit_code(), 1);
    }
}
