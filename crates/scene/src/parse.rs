//! The `.rad` scene grammar (`readobj.c`, `fgetword.c`, `readfargs.c`):
//! comments, `!command` lines run through `sh`, primitives with counted
//! argument lists, aliases, modifier resolution to the most recent definition.

use crate::object::{Loc, ObjId, Object};
use crate::types::ObjType;
use crate::{Result, Scene, SceneError};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Accumulates objects from any number of files, commands and streams.
pub struct Parser {
    objects: Vec<Object>,
    /// name -> most recent modifier definition
    modifiers: HashMap<String, ObjId>,
    base_dir: PathBuf,
    depth: usize,
    /// Warnings collected (empty files, bad command status).
    pub warnings: Vec<String>,
}

/// True if `s` is a number as Radiance's `isflt` accepts it (no inf/nan words).
pub fn is_real(s: &str) -> bool {
    let b = s.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'+' || b[i] == b'-') { i += 1; }
    let d0 = i;
    while i < b.len() && b[i].is_ascii_digit() { i += 1; }
    let mut nd = i - d0;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let d1 = i;
        while i < b.len() && b[i].is_ascii_digit() { i += 1; }
        nd += i - d1;
    }
    if nd == 0 { return false; }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        if i < b.len() && (b[i] == b'+' || b[i] == b'-') { i += 1; }
        let d2 = i;
        while i < b.len() && b[i].is_ascii_digit() { i += 1; }
        if i == d2 { return false; }
    }
    i == b.len()
}

/// Parse a real number word, Radiance style.
pub fn parse_real(s: &str) -> Option<f64> {
    if is_real(s) { s.parse().ok() } else { None }
}

fn is_int(s: &str) -> bool {
    let t = s.strip_prefix(['+', '-']).unwrap_or(s);
    !t.is_empty() && t.bytes().all(|c| c.is_ascii_digit())
}

/// Word scanner over one input buffer, tracking line numbers.
struct Words<'a> {
    b: &'a [u8],
    pos: usize,
    line: u32,
}

impl<'a> Words<'a> {
    fn skip_ws(&mut self) {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            if self.b[self.pos] == b'\n' { self.line += 1; }
            self.pos += 1;
        }
    }
    fn peek(&self) -> Option<u8> { self.b.get(self.pos).copied() }
    /// Rest of the line (for comments and commands); backslash-newline continues.
    fn rest_of_line(&mut self, continuation: bool) -> String {
        let mut out = Vec::new();
        while self.pos < self.b.len() {
            let c = self.b[self.pos];
            if c == b'\n' || c == b'\r' {
                let escaped = continuation && out.last() == Some(&b'\\');
                self.pos += 1;
                if c == b'\r' && self.peek() == Some(b'\n') { self.pos += 1; }
                self.line += 1;
                if escaped {
                    out.pop();
                    out.push(b' ');
                    continue;
                }
                break;
            }
            out.push(c);
            self.pos += 1;
        }
        String::from_utf8_lossy(&out).into_owned()
    }
    /// Next word (quotes removed, whitespace inside quotes kept); None at EOF.
    fn word(&mut self) -> Option<String> {
        self.skip_ws();
        if self.pos >= self.b.len() { return None; }
        let mut out = Vec::new();
        let mut quote: Option<u8> = None;
        while self.pos < self.b.len() {
            let c = self.b[self.pos];
            match quote {
                Some(q) if c == q => { quote = None; }
                Some(_) => { if c == b'\n' { self.line += 1; } out.push(c); }
                None if c == b'"' || c == b'\'' => { quote = Some(c); }
                None if c.is_ascii_whitespace() => break,
                None => out.push(c),
            }
            self.pos += 1;
        }
        Some(String::from_utf8_lossy(&out).into_owned())
    }
}

/// Run `cmd` through `sh` in `dir` (standard input closed, standard error passed on).
fn run_command(cmd: &str, dir: &Path) -> std::io::Result<std::process::Output> {
    std::process::Command::new("sh").arg("-c").arg(cmd).current_dir(dir)
        .stdin(std::process::Stdio::null()).stderr(std::process::Stdio::inherit()).output()
}

/// Radiance's generators: programs that only write a scene to standard output, so
/// several of them may run at once (house_pool has 61 `!xform` lines).
const GENERATORS: &[&str] = &["xform", "genbox", "genrev", "genprism", "genworm", "gensurf", "genblinds",
    "gensky", "gendaylit", "genbranch", "genclock", "gencat", "replmarks", "obj2rad", "mgf2rad", "rad2mgf"];

/// A command that can run before its turn: a generator, without shell syntax that
/// could write files or run other programs (redirection, pipes, lists, substitution).
fn pure_generator(cmd: &str) -> bool {
    let prog = cmd.split_whitespace().next().unwrap_or("");
    let prog = prog.rsplit('/').next().unwrap_or(prog);
    GENERATORS.contains(&prog) && !cmd.contains(['>', '<', '|', ';', '&', '`', '$', '\n'])
}

/// The outputs of the top-level generator commands of `data` (by the byte offset of
/// their `!`), run in parallel before the buffer is parsed; each is parsed in its turn.
/// Only when the buffer has several; the scan stops at the first other command (it
/// runs in its turn, and so does everything after it) and at syntax it does not follow.
fn prefetch(data: &[u8], dir: &Path) -> HashMap<usize, std::io::Result<std::process::Output>> {
    let cmds = scan_generators(data);
    let mut out = HashMap::new();
    if cmds.len() < 2 { return out; }
    let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(cmds.len());
    if workers < 2 { return out; }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::Mutex::new(Vec::with_capacity(cmds.len()));
    std::thread::scope(|sc| {
        for _ in 0..workers {
            sc.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some((at, cmd)) = cmds.get(k) else { break };
                let r = run_command(cmd, dir);
                done.lock().unwrap_or_else(|e| e.into_inner()).push((*at, r));
            });
        }
    });
    out.extend(done.into_inner().unwrap_or_else(|e| e.into_inner()));
    out
}

/// Primitives the scan for generator commands passes without finding one before it stops.
const SCAN_PRIMITIVES: usize = 64;

/// The leading generator commands of `data` for [`prefetch`]: (offset of the `!`, command).
fn scan_generators(data: &[u8]) -> Vec<(usize, String)> {
    let mut cmds: Vec<(usize, String)> = Vec::new();
    let mut w = Words { b: data, pos: 0, line: 1 };
    let mut prims_since = 0;
    'scan: loop {
        w.skip_ws();
        match w.peek() {
            None => break,
            Some(b'#') => { w.rest_of_line(false); }
            Some(b'!') => {
                let at = w.pos;
                w.pos += 1;
                let cmd = w.rest_of_line(true);
                // up to the first other command: it could write what a later one reads
                if !pure_generator(&cmd) { break; }
                cmds.push((at, cmd));
                prims_since = 0;
            }
            Some(_) => {
                // a geometry file has no commands to find: the scan reads the text a second
                // time, so it gives up after a few primitives without one
                prims_since += 1;
                if prims_since > SCAN_PRIMITIVES { break; }
                // modifier, type, name, then alias's reference or three counted argument lists
                let (Some(_), Some(t), Some(_)) = (w.word(), w.word(), w.word()) else { break };
                if t == "alias" { if w.word().is_none() { break } continue; }
                for _ in 0..3 {
                    let Some(n) = w.word().and_then(|s| s.parse::<usize>().ok()) else { break 'scan };
                    for _ in 0..n { if w.word().is_none() { break 'scan } }
                }
            }
        }
    }
    cmds
}

impl Parser {
    /// A parser whose relative file names are taken from `base_dir`.
    pub fn new(base_dir: &Path) -> Self {
        Parser { objects: Vec::new(), modifiers: HashMap::new(), base_dir: base_dir.to_path_buf(), depth: 0, warnings: Vec::new() }
    }

    /// Parse a scene file (relative names are taken from the current directory).
    pub fn parse_file(&mut self, path: &Path) -> Result<()> {
        let data = std::fs::read(path).map_err(|e| SceneError::Open {
            what: "scene file", path: path.display().to_string(), reason: e.to_string() })?;
        let dir = path.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p })
            .unwrap_or(Path::new(".")).to_path_buf();
        let n0 = self.objects.len();
        self.parse_bytes(&data, &path.display().to_string(), &dir)?;
        if self.objects.len() == n0 {
            self.warnings.push(format!("({}): empty file", path.display()));
        }
        Ok(())
    }

    /// Parse scene text from a reader.
    pub fn parse_reader(&mut self, mut r: impl Read, name: &str, dir: &Path) -> Result<()> {
        let mut data = Vec::new();
        r.read_to_end(&mut data).map_err(|e| SceneError::Other(format!("{name}: read error: {e}")))?;
        self.parse_bytes(&data, name, dir)
    }

    /// Run a command through `sh` in `dir` and parse its output.
    pub fn parse_command(&mut self, cmd: &str, dir: &Path) -> Result<()> {
        self.parse_command_output(cmd, dir, None)
    }

    /// [`Parser::parse_command`] with the command's output already at hand (`prefetch`).
    fn parse_command_output(&mut self, cmd: &str, dir: &Path, ran: Option<std::io::Result<std::process::Output>>) -> Result<()> {
        if self.depth > 32 {
            return Err(SceneError::Other(format!("!{cmd}: commands nested too deeply")));
        }
        let out = ran.unwrap_or_else(|| run_command(cmd, dir))
            .map_err(|e| SceneError::Other(format!("cannot run command \"{cmd}\": {e}")))?;
        if !out.status.success() {
            // Radiance only warns here; a failed include (e.g. `!xform missing.rad`)
            // would then silently render a different scene, so we stop instead.
            return Err(SceneError::Other(format!("command \"{cmd}\" failed ({}) in {}", out.status, dir.display())));
        }
        self.depth += 1;
        let r = self.parse_bytes(&out.stdout, &format!("!{cmd}"), dir);
        self.depth -= 1;
        r
    }

    /// Parse a buffer of scene text. `name` is used in messages, `dir` for commands.
    pub fn parse_bytes(&mut self, data: &[u8], name: &str, dir: &Path) -> Result<()> {
        let file: Arc<str> = Arc::from(name);
        let mut pre = prefetch(data, dir);
        let mut w = Words { b: data, pos: 0, line: 1 };
        loop {
            w.skip_ws();
            match w.peek() {
                None => return Ok(()),
                Some(b'#') => { w.rest_of_line(false); }
                Some(b'!') => {
                    let ran = pre.remove(&w.pos);
                    w.pos += 1;
                    let line = w.line;
                    let cmd = w.rest_of_line(true);
                    self.parse_command_output(&cmd, dir, ran).map_err(|e| match e {
                        SceneError::Other(m) => SceneError::at(Loc { file: file.clone(), line }, m),
                        e => e,
                    })?;
                }
                Some(_) => self.primitive(&mut w, &file)?,
            }
        }
    }

    fn primitive(&mut self, w: &mut Words, file: &Arc<str>) -> Result<()> {
        let loc = Loc { file: file.clone(), line: w.line };
        let modname = w.word().unwrap_or_default();
        let Some(tname) = w.word() else {
            return Err(SceneError::at(&loc, format!("missing type after modifier \"{}\" (truncated file?)", trunc(&modname))));
        };
        let Some(name) = w.word() else {
            return Err(SceneError::at(&loc, format!("missing identifier after type \"{}\"", trunc(&tname))));
        };
        if modname.contains('\t') || name.contains('\t') {
            return Err(SceneError::at(&loc, "tab in modifier or identifier name"));
        }
        if name == "void" || name == "inherit" {
            return Err(SceneError::at(&loc, format!("illegal identifier \"{name}\"")));
        }
        if tname == "alias" {
            let Some(refname) = w.word() else {
                return Err(SceneError::at(&loc, format!("missing reference for alias \"{}\"", trunc(&name))));
            };
            let Some(target) = self.modifiers.get(&refname).copied() else {
                return Err(SceneError::at(&loc, format!("undefined alias reference \"{}\" for \"{}\"", trunc(&refname), trunc(&name))));
            };
            let modifier = if modname == "inherit" {
                self.objects[target].modifier
            } else {
                self.lookup_modifier(&modname, &loc, &name)?
            };
            let t = &self.objects[target];
            let obj = Object {
                otype: ObjType::Alias, name: name.clone(), modifier, sargs: vec![refname],
                fargs: Vec::new(), alias_of: Some(target), loc,
            };
            let _ = t;
            self.push(obj);
            return Ok(());
        }
        let Some(otype) = ObjType::from_name(&tname) else {
            return Err(SceneError::at(&loc, format!("unknown type \"{}\" for object \"{}\"", trunc(&tname), trunc(&name))));
        };
        let modifier = self.lookup_modifier(&modname, &loc, &name)?;
        let bad = |what: &str| SceneError::at(&loc, format!("bad {what} arguments for {} \"{}\"", otype.name(), trunc(&name)));
        // string arguments
        let n = Self::count(w).ok_or_else(|| bad("string"))?;
        let mut sargs = Vec::with_capacity(n.min(1024));
        for _ in 0..n { sargs.push(w.word().ok_or_else(|| bad("string"))?); }
        // integer arguments
        let n = Self::count(w).ok_or_else(|| bad("integer"))?;
        for _ in 0..n {
            let s = w.word().ok_or_else(|| bad("integer"))?;
            if !is_int(&s) { return Err(bad("integer")); }
        }
        if n != 0 { return Err(bad("integer")); }
        // real arguments
        let n = Self::count(w).ok_or_else(|| bad("real"))?;
        let mut fargs = Vec::with_capacity(n.min(1 << 20));
        for _ in 0..n {
            let s = w.word().ok_or_else(|| bad("real"))?;
            fargs.push(parse_real(&s).ok_or_else(|| bad("real"))?);
        }
        let obj = Object { otype, name, modifier, sargs, fargs, alias_of: None, loc };
        crate::parse::check_args(&obj)?;
        self.push(obj);
        Ok(())
    }

    fn count(w: &mut Words) -> Option<usize> {
        let s = w.word()?;
        if !is_int(&s) { return None; }
        let n: i64 = s.parse().ok()?;
        if !(0..=(1 << 28)).contains(&n) { return None; }
        Some(n as usize)
    }

    fn lookup_modifier(&self, modname: &str, loc: &Loc, name: &str) -> Result<Option<ObjId>> {
        if modname == "void" { return Ok(None); }
        match self.modifiers.get(modname) {
            Some(&id) => Ok(Some(id)),
            None => Err(SceneError::at(loc, format!("undefined modifier \"{}\" for object \"{}\"", trunc(modname), trunc(name)))),
        }
    }

    fn push(&mut self, obj: Object) {
        let id = self.objects.len();
        let is_mod = !obj.otype.is_geometry();
        let name = obj.name.clone();
        self.objects.push(obj);
        if is_mod {
            // Radiance keeps the earlier index for an identical redefinition
            if let Some(&prev) = self.modifiers.get(&name) {
                if eq_objects(&self.objects, id, prev) { return; }
            }
            self.modifiers.insert(name, id);
        }
    }

    /// Add an already-built object (octree/mesh readers), keeping modifier lookup current.
    pub fn push_object(&mut self, obj: Object) { self.push(obj) }

    /// The scene read so far.
    pub fn finish(self) -> Scene {
        for w in &self.warnings { let _ = w; }
        Scene { objects: self.objects, header: Vec::new(), cube: None, base_dir: self.base_dir }
    }
}

/// Radiance's `eqreal`: equal to within FTINY relative.
fn eq_real(a: f64, b: f64) -> bool {
    let d = if b != 0.0 { a / b - 1.0 } else { a };
    (-1e-7..=1e-7).contains(&d)
}

/// Radiance's `eqobjects`: same type, arguments and modifier chain. String
/// arguments that name modifiers (alias, illum, mirror, mixtures, antimatter)
/// are compared by name, a simplification of Radiance's recursive check.
fn eq_objects(objs: &[Object], mut a: usize, mut b: usize) -> bool {
    let mut guard = 0;
    while a != b {
        guard += 1;
        if guard > 10_000 { return false; }
        let (oa, ob) = (&objs[a], &objs[b]);
        if oa.otype != ob.otype || oa.sargs != ob.sargs || oa.fargs.len() != ob.fargs.len() { return false; }
        if !oa.fargs.iter().zip(&ob.fargs).all(|(x, y)| eq_real(*x, *y)) { return false; }
        if oa.alias_of != ob.alias_of { return false; }
        match (oa.modifier, ob.modifier) {
            (None, None) => return true,
            (Some(x), Some(y)) => { a = x; b = y; }
            _ => return false,
        }
    }
    true
}

fn trunc(s: &str) -> String {
    if s.len() > 64 {
        let mut e = 64;
        while !s.is_char_boundary(e) { e -= 1; }
        format!("{}...", &s[..e])
    } else { s.to_string() }
}

/// Check argument counts of an object against its type (`bad number of arguments`).
pub fn check_args(o: &Object) -> Result<()> {
    use ObjType::*;
    let ns = o.sargs.len();
    let nf = o.fargs.len();
    let ok = match o.otype {
        Polygon => ns == 0 && nf >= 9 && nf.is_multiple_of(3),
        Sphere | Bubble => ns == 0 && nf == 4,
        Cone | Cup => ns == 0 && nf == 8,
        Cylinder | Tube => ns == 0 && nf == 7,
        Ring => ns == 0 && nf == 8,
        Source => ns == 0 && nf == 4,
        Instance | Mesh => ns >= 1 && nf == 0,
        Plastic | Metal => ns == 0 && nf == 5,
        Trans => ns == 0 && nf == 7,
        Glass => ns == 0 && (nf == 3 || nf == 4),
        Dielectric => ns == 0 && nf == 5,
        Interface => ns == 0 && nf == 8,
        Light => ns == 0 && nf == 3,
        Illum => ns <= 1 && nf == 3,
        Glow => ns == 0 && nf == 4,
        Spotlight => ns == 0 && nf == 7,
        Mirror => ns <= 1 && nf == 3,
        Plastic2 | Metal2 => ns >= 4 && nf == 6,
        Trans2 => ns >= 4 && nf == 8,
        Ashik2 => ns >= 4 && nf == 8,
        Plasfunc | Metfunc => ns >= 2 && nf >= 4,
        Transfunc => ns >= 2 && nf >= 6,
        BRTDfunc => ns >= 10 && nf >= 9,
        Plasdata | Metdata => ns >= 3 && nf >= 4,
        Transdata => ns >= 3 && nf >= 6,
        Colorfunc => ns >= 4,
        Brightfunc => ns >= 2,
        Colordata => ns >= 7,
        Brightdata => ns >= 3,
        Colorpict => ns >= 7 || ns == 5 || ns == 6 || ns == 4,
        Texfunc => ns >= 4,
        Texdata => ns >= 8,
        Mixfunc => ns >= 4,
        Mixdata => ns >= 5,
        Mixpict => ns >= 7,
        Mixtext => ns >= 4 && nf >= 9,
        Colortext => ns >= 2 && nf >= 15,
        Brighttext => ns >= 2 && nf >= 11,
        Antimatter => nf == 0,
        Mist => ns <= 32 && matches!(nf, 0 | 3 | 6 | 7),
        BSDF => ns >= 6,
        ABSDF => ns >= 5,
        WGMDfunc => ns >= 13 && nf >= 9,
        Prism1 => ns >= 5,
        Prism2 => ns >= 9,
        _ => true,
    };
    if ok { Ok(()) } else {
        Err(SceneError::at(&o.loc, format!("bad number of arguments for {} ({} strings, {} reals)", o.describe(), ns, nf)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Scene> {
        let mut p = Parser::new(Path::new("."));
        p.parse_bytes(s.as_bytes(), "test.rad", Path::new("."))?;
        Ok(p.finish())
    }

    #[test]
    fn generators_run_ahead_only_when_safe() {
        assert!(pure_generator("xform -rz 90 -t 1 2 3 chair.rad"));
        assert!(pure_generator("gensky 3 21 12 -a 40"));
        for c in ["xform a.rad > b.rad", "xform a.rad | xform -s 2", "xform a; rm b", "echo void", "cat x.rad",
            "xform `cat list`", "xform $HOME/a.rad", "genbox m b 1 1 1 && touch f"] {
            assert!(!pure_generator(c), "{c}");
        }
        // the leading generators, through primitives, comments, aliases and continued lines,
        // up to the first other command
        let text = "!xform a.rad\n# c\nvoid plastic m 0 0 5 1 1 1 0 0\nm alias n m\n  !genbox m b \\\n 1 1 1\n!cat x\n!xform c.rad\n";
        let got = scan_generators(text.as_bytes());
        let want = vec![(0, "xform a.rad".to_string()), (text.find("!genbox").unwrap(), "genbox m b  1 1 1".to_string())];
        assert_eq!(got.iter().map(|x| x.0).collect::<Vec<_>>(), want.iter().map(|x| x.0).collect::<Vec<_>>());
        assert!(got[1].1.starts_with("genbox m b") && got[1].1.ends_with("1 1 1"), "{:?}", got[1].1);
        // a primitive the scan cannot follow ends it
        assert_eq!(scan_generators(b"!xform a\nvoid plastic m x\n!xform b\n").len(), 1);
        // and so does a run of primitives without a command (a geometry file is not read twice)
        let many: String = (0..SCAN_PRIMITIVES + 1).map(|k| format!("void plastic m{k} 0 0 5 1 1 1 0 0\n")).collect();
        assert_eq!(scan_generators(format!("!xform a\n{many}!xform b\n").as_bytes()).len(), 1);
        let few: String = (0..SCAN_PRIMITIVES).map(|k| format!("void plastic m{k} 0 0 5 1 1 1 0 0\n")).collect();
        assert_eq!(scan_generators(format!("!xform a\n{few}!xform b\n").as_bytes()).len(), 2);
    }

    #[test]
    fn prefetched_commands_parse_in_their_turn() {
        // commands run ahead must give the same scene, in file order (sh's echo stands in:
        // not a generator, so this checks the in-turn path; the prefetch path is the same
        // parse of the same output)
        let s = parse("!echo void plastic a 0 0 5 1 1 1 0 0\nvoid plastic b 0 0 5 1 1 1 0 0\n!echo void plastic c 0 0 5 1 1 1 0 0\n").unwrap();
        let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["a", "b", "c"]);
    }

    #[test]
    fn basic_primitives_and_modifiers() {
        let s = parse("# comment\nvoid plastic red 0 0 5 .5 .1 .1 0 0\nred sphere ball 0 0 4 0 0 0 1\nred polygon floor\n0\n0\n9 0 0 0 1 0 0 1 1 0\n").unwrap();
        assert_eq!(s.objects.len(), 3);
        assert_eq!(s.objects[1].modifier, Some(0));
        assert_eq!(s.objects[2].loc.line, 4);
        assert_eq!(s.objects[0].fargs, vec![0.5, 0.1, 0.1, 0.0, 0.0]);
    }

    #[test]
    fn redefinition_affects_later_only() {
        let s = parse("void plastic m 0 0 5 1 1 1 0 0\nm sphere a 0 0 4 0 0 0 1\nvoid metal m 0 0 5 1 1 1 0 0\nm sphere b 0 0 4 0 0 0 1\n").unwrap();
        assert_eq!(s.objects[1].modifier, Some(0));
        assert_eq!(s.objects[3].modifier, Some(2));
    }

    #[test]
    fn alias_and_inherit() {
        let s = parse("void plastic m 0 0 5 1 1 1 0 0\nvoid brightfunc p 2 x y.cal 0 0\ninherit alias m2 m\np alias m3 m\n").unwrap();
        assert_eq!(s.objects[2].alias_of, Some(0));
        assert_eq!(s.objects[2].modifier, None);
        assert_eq!(s.objects[3].modifier, Some(1));
    }

    #[test]
    fn identical_redefinition_keeps_earlier_number() {
        let s = parse("void plastic m 0 0 5 1 1 1 0 0\nvoid plastic m 0 0 5 1 1 1 0 0\nm sphere a 0 0 4 0 0 0 1\n").unwrap();
        assert_eq!(s.objects[2].modifier, Some(0));
        let s = parse("void plastic m 0 0 5 1 1 1 0 0\nvoid plastic m 0 0 5 1 1 .5 0 0\nm sphere a 0 0 4 0 0 0 1\n").unwrap();
        assert_eq!(s.objects[2].modifier, Some(1));
    }

    #[test]
    fn quoted_strings() {
        let s = parse("void brightfunc f 2 \"a b\" x.cal 0 0\n").unwrap();
        assert_eq!(s.objects[0].sargs[0], "a b");
    }

    #[test]
    fn errors_name_place() {
        let e = parse("void plastic m 0 0 5 1 1 1 0 0\n\nm sphere a 0 0 3 0 0 0\n").unwrap_err().to_string();
        assert!(e.contains("test.rad:3") && e.contains("bad number of arguments"), "{e}");
        let e = parse("void plastik m 0 0 5 1 1 1 0 0\n").unwrap_err().to_string();
        assert!(e.contains("unknown type \"plastik\""), "{e}");
        let e = parse("nomod sphere a 0 0 4 0 0 0 1\n").unwrap_err().to_string();
        assert!(e.contains("undefined modifier \"nomod\""), "{e}");
        let e = parse("void plastic m 0 0 5 1 1 1 0\n").unwrap_err().to_string();
        assert!(e.contains("bad real arguments"), "{e}");
        let e = parse("void plastic m 0 0 5 1 1 1 0 inf\n").unwrap_err().to_string();
        assert!(e.contains("bad real"), "{e}");
        let e = parse("void plastic m 0 1 3 5 1 1 1 0 0\n").unwrap_err().to_string();
        assert!(e.contains("bad integer"), "{e}");
        assert!(parse("void plastic").is_err());
    }

    #[test]
    fn commands_run_through_sh() {
        let s = parse("!echo void plastic m 0 0 5 1 1 1 0 0\nm sphere a 0 0 4 0 0 0 1\n").unwrap();
        assert_eq!(s.objects.len(), 2);
    }

    #[test]
    fn reals_like_radiance() {
        for ok in ["1", "-1", ".5", "5.", "1e3", "1.5E-3", "+2"] { assert!(is_real(ok), "{ok}"); }
        for bad in ["inf", "nan", "1e", ".", "-", "1x", "e5", ""] { assert!(!is_real(bad), "{bad}"); }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        let mut data = vec![0u8, 255, 3, 7, 10, 13];
        data.extend(std::iter::repeat_n(b'x', 10_000_000));
        let mut p = Parser::new(Path::new("."));
        assert!(p.parse_bytes(&data, "g", Path::new(".")).is_err());
    }
}
