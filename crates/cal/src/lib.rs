//! candela-cal: Radiance's function-file (`.cal`) language.
//! OWNER: cal helper. The public API below is the contract the renderer uses;
//! internals may change freely, signatures only by agreement.
//!
//! Semantics follow Radiance's `calexpr.c`, `caldefn.c`, `calfunc.c` and
//! `rt/func.c`: context-qualified names bound when a definition is parsed,
//! late-bound definitions, `=` variables cached per evaluation, `:` constants
//! folded, lazily evaluated function arguments, `if`/`select`/`min`/`max`,
//! Radiance's `rand`, `noise3*` and `fnoise3`, and Radiance's `errno`
//! behaviour (division by zero, library-call errors).
//!
//! Expressions are compiled once into a compact constant-folded node array
//! (non-recursive functions inlined, recursive ones called with frames),
//! evaluated without heap allocation (a per-thread scratch buffer is reused).

use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod compile;
pub mod data;
mod lib_fns;
pub mod noise;
mod parse;
pub mod rcalc;
pub mod wgsl;

pub use lib_fns::MathMode;

use compile::{Compiler, Ctx, EvalState, Program};
use lib_fns::LibSet;
use parse::Names;

/// A compile or load error (file, line and message).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct CalError(pub String);

/// What the renderer provides while an expression is evaluated: ray channels
/// (`$1..$27`: Dx Dy Dz Nx Ny Nz Px Py Pz T Rdot S Tx Ty Tz Ix Iy Iz Jx Jy Jz Kx Ky Kz Ts Lu Lv,
/// as Radiance's `func.c` `chanvalue` numbers them) and the primitive's real arguments.
///
/// Extra channels used by some material types (see [`EXTRA_CHANNELS`]):
/// `$28..$34` = NxP NyP NzP RdotP CrP CgP CbP (BRDF types), `$35..$37` = DxA DyA DzA (prisms).
pub trait Env {
    /// Channel `n` (1-based).
    fn channel(&self, n: usize) -> f64;
    /// Real argument `n` (1-based); `arg(0)` is [`Env::nargs`].
    fn arg(&self, n: usize) -> f64;
    /// Number of real arguments.
    fn nargs(&self) -> usize;
}

/// Names of the channel variables defined by [`CalLibrary::new`], in channel order
/// (index 0 = `$1`). Entries 27.. are the extra material channels.
pub const CHANNEL_NAMES: [&str; 37] = [
    "Dx", "Dy", "Dz", "Nx", "Ny", "Nz", "Px", "Py", "Pz", "T", "Rdot", "S", "Tx", "Ty", "Tz", "Ix", "Iy", "Iz", "Jx",
    "Jy", "Jz", "Kx", "Ky", "Kz", "Ts", "Lu", "Lv", "NxP", "NyP", "NzP", "RdotP", "CrP", "CgP", "CbP", "DxA", "DyA",
    "DzA",
];

/// Extra channel numbers (beyond Radiance's 27) the renderer may supply.
pub const EXTRA_CHANNELS: std::ops::RangeInclusive<usize> = 28..=37;

/// A simple [`Env`] with fixed values (tests, tools).
#[derive(Clone, Debug, Default)]
pub struct SimpleEnv {
    /// Channel values, index 0 = `$1`.
    pub chans: Vec<f64>,
    /// Real arguments, index 0 = `arg(1)`.
    pub args: Vec<f64>,
}

impl Env for SimpleEnv {
    fn channel(&self, n: usize) -> f64 {
        n.checked_sub(1).and_then(|i| self.chans.get(i)).copied().unwrap_or(0.0)
    }
    fn arg(&self, n: usize) -> f64 {
        if n == 0 {
            return self.args.len() as f64;
        }
        self.args.get(n - 1).copied().unwrap_or(0.0)
    }
    fn nargs(&self) -> usize {
        self.args.len()
    }
}

/// A compiled expression, ready to evaluate (cheap to clone, `Send + Sync`).
#[derive(Clone, Debug)]
pub struct Expr {
    prog: Arc<Program>,
    root: u32,
}

impl Expr {
    /// If the expression folded to a constant, its value.
    pub fn constant(&self) -> Option<f64> {
        match self.prog.nodes.get(self.root as usize) {
            Some(compile::Node::Num(v)) => Some(*v),
            _ => None,
        }
    }
    /// Number of nodes in the compiled program (diagnostics).
    pub fn size(&self) -> usize {
        self.prog.nodes.len()
    }
    #[allow(dead_code)]
    pub(crate) fn program(&self) -> &Program {
        &self.prog
    }
    #[allow(dead_code)]
    pub(crate) fn root_id(&self) -> u32 {
        self.root
    }
}

/// All loaded definitions: built-ins, `rayinit.cal`, function files, `-e` definitions.
/// Built once at scene load (mutably), then shared read-only by all threads.
#[derive(Clone, Debug)]
pub struct CalLibrary {
    names: Names,
    loaded: HashSet<String>,
    raypath: Vec<String>,
    /// Compiled expressions by (kind, text or function name, file, arguments): a scene's
    /// modifiers repeat the same few expressions (every instance of a textured mesh, every
    /// luminaire of one IES file), and a compile walks every definition the expression
    /// reaches. Cleared whenever definitions or compile modes change.
    memo: HashMap<(u8, String, Option<PathBuf>, usize), Expr>,
}

impl Default for CalLibrary {
    fn default() -> Self {
        Self::new()
    }
}

thread_local! {
    static STATE: RefCell<EvalState> = const { RefCell::new(EvalState::new()) };
}

/// Context name Radiance gives a function file (`getfunc`): suffix `.cal`
/// removed, characters that are not identifier characters replaced by `_`.
pub fn context_name(file: &str) -> String {
    let mut s = file.to_string();
    if s.len() > 4 && s.is_char_boundary(s.len() - 4) && s[s.len() - 4..].eq_ignore_ascii_case(".cal") {
        s.truncate(s.len() - 4);
    }
    s
}

/// Search a colon-separated RAYPATH-style list like Radiance's `getpath`:
/// absolute names and names starting with `.` or `~` are not searched.
pub fn find_on_path(name: &str, raypath: &[String]) -> Option<PathBuf> {
    if name.is_empty() {
        return None;
    }
    if name.starts_with('/') || name.starts_with('.') || name.starts_with('~') {
        let p = if let Some(rest) = name.strip_prefix("~/") {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(rest)).unwrap_or_else(|| PathBuf::from(name))
        } else {
            PathBuf::from(name)
        };
        return if p.is_file() { Some(p) } else { None };
    }
    for dir in raypath {
        let p = if dir.is_empty() { PathBuf::from(name) } else { Path::new(dir).join(name) };
        if p.is_file() {
            return Some(p);
        }
    }
    None
}

/// The RAYPATH list from the environment (default `.:/usr/local/lib/ray`).
pub fn env_raypath() -> Vec<String> {
    let s = std::env::var("RAYPATH").unwrap_or_else(|_| ".:/usr/local/lib/ray".to_string());
    s.split(':').map(|x| x.to_string()).collect()
}

impl CalLibrary {
    /// Built-in functions and the ray channel variables only (no rayinit.cal).
    pub fn new() -> Self {
        let mut names = Names::new(LibSet::Rt, MathMode::Checked);
        let mut src = String::new();
        for (i, n) in CHANNEL_NAMES.iter().enumerate() {
            src.push_str(&format!("{n}=${};", i + 1));
        }
        names.compile_source(&src, "").expect("built-in channel definitions");
        CalLibrary { names, loaded: HashSet::new(), raypath: env_raypath(), memo: HashMap::new() }
    }

    /// Library for rcalc: rcalc's built-ins (`in`, constant `PI`), `$N = e`
    /// output statements allowed; no ray channels.
    pub(crate) fn new_rcalc() -> Self {
        let mut names = Names::new(LibSet::Rcalc, MathMode::Lenient);
        names.outchan = true;
        names.compile_source("PI:3.14159265358979323846;", "").expect("PI");
        CalLibrary { names, loaded: HashSet::new(), raypath: env_raypath(), memo: HashMap::new() }
    }

    /// Choose how NaN / infinite results of library calls and `^` are treated
    /// (default [`MathMode::Checked`], as the Radiance sources and spec describe).
    pub fn set_math_mode(&mut self, m: MathMode) {
        self.memo.clear();
        self.names.mode = m;
    }

    /// Replace the search path used for function files (default: `$RAYPATH`).
    pub fn set_raypath(&mut self, dirs: Vec<String>) {
        self.raypath = dirs;
    }

    /// Enable/disable Radiance's parse-time constant reduction (on by default;
    /// rcalc's `-n` turns it off).
    pub(crate) fn set_rconst(&mut self, on: bool) {
        self.memo.clear();
        self.names.rconst = on;
    }

    pub(crate) fn names(&self) -> &Names {
        &self.names
    }

    fn locate(&self, path: &Path) -> Option<PathBuf> {
        if path.is_file() {
            return Some(path.to_path_buf());
        }
        find_on_path(&path.to_string_lossy(), &self.raypath)
    }

    /// Load a function file (once; later calls with the same file are no-ops) into
    /// the context Radiance gives it. The path should be the name as written in
    /// the scene (it names the context); relative names not found as given are
    /// searched along RAYPATH. `rayinit.cal` is loaded into the global context.
    pub fn load_file(&mut self, path: &Path) -> Result<(), CalError> {
        let s = path.to_string_lossy().to_string();
        let global = path.file_name().map(|f| f == "rayinit.cal").unwrap_or(false);
        let ctx = if global { String::new() } else { context_name(&s) };
        let key = {
            let mut n = self.names.clone_context_only();
            n.set_context(&ctx);
            n.context
        };
        if self.loaded.contains(&key) {
            return Ok(());
        }
        let full = self.locate(path).ok_or_else(|| CalError(format!("cannot find function file \"{s}\"")))?;
        let text = std::fs::read(&full).map_err(|e| CalError(format!("{}: cannot open: {e}", full.display())))?;
        let text = String::from_utf8_lossy(&text).into_owned();
        self.memo.clear();
        self.names.set_context(&ctx);
        let r = self.names.compile_source(&text, &full.to_string_lossy());
        self.names.set_context("");
        r?;
        self.loaded.insert(key);
        Ok(())
    }

    /// Load a file into the global context (like `-f file` on the command line).
    pub fn load_file_global(&mut self, path: &Path) -> Result<(), CalError> {
        let s = path.to_string_lossy().to_string();
        let full = self.locate(path).ok_or_else(|| CalError(format!("cannot find function file \"{s}\"")))?;
        let text = std::fs::read(&full).map_err(|e| CalError(format!("{}: cannot open: {e}", full.display())))?;
        let text = String::from_utf8_lossy(&text).into_owned();
        self.memo.clear();
        self.names.set_context("");
        self.names.compile_source(&text, &full.to_string_lossy())
    }

    /// Add definitions from text (`-e` on the command line, or a whole file's text).
    pub fn define(&mut self, src: &str, origin: &str) -> Result<(), CalError> {
        self.memo.clear();
        self.names.set_context("");
        self.names.compile_source(src, origin)
    }

    fn enter_file(&mut self, file: Option<&Path>) -> Result<(), CalError> {
        match file {
            None => self.names.set_context(""),
            Some(f) if f.as_os_str() == "." => self.names.set_context(""),
            Some(f) => {
                self.load_file(f)?;
                let global = f.file_name().map(|x| x == "rayinit.cal").unwrap_or(false);
                let ctx = if global { String::new() } else { context_name(&f.to_string_lossy()) };
                self.names.set_context(&ctx);
            }
        }
        Ok(())
    }

    /// Compile an expression (a variable name like `skybr`, or any expression text)
    /// as a primitive referring to `file` (`None` or `"."` = no file) would see it.
    /// The file is loaded first if it was not yet.
    pub fn compile(&mut self, expr: &str, file: Option<&Path>) -> Result<Expr, CalError> {
        self.enter_file(file)?;
        let key = (0u8, expr.to_string(), file.map(Path::to_path_buf), 0usize);
        if let Some(e) = self.memo.get(&key) { return Ok(e.clone()); }
        let origin = format!("expression \"{}\"", expr.chars().take(60).collect::<String>());
        let ast = self.names.parse_expr(expr, &origin);
        self.names.set_context("");
        let ast = ast?;
        let mut c = Compiler::new(&self.names);
        let root = c.root(&ast).map_err(|m| CalError(format!("{origin}: {m}")))?;
        let e = Expr { prog: Arc::new(c.finish()), root };
        self.memo.insert(key, e.clone());
        Ok(e)
    }

    /// Compile a call of function `name` with `nargs` arguments supplied at
    /// evaluation time ([`CalLibrary::eval_fn`]); like Radiance's `funvalue`
    /// (used by BRDF-function materials).
    pub fn compile_function(&mut self, name: &str, nargs: usize, file: Option<&Path>) -> Result<Expr, CalError> {
        self.enter_file(file)?;
        let key = (1u8, name.to_string(), file.map(Path::to_path_buf), nargs);
        if let Some(e) = self.memo.get(&key) { return Ok(e.clone()); }
        let slot = self.names.insert_ref(name);
        self.names.set_context("");
        let mut c = Compiler::new(&self.names);
        let root = c.call_root(slot, nargs).map_err(|m| CalError(format!("{name}: {m}")))?;
        let e = Expr { prog: Arc::new(c.finish()), root };
        self.memo.insert(key, e.clone());
        Ok(e)
    }

    /// Evaluate. Errors (division by zero, bad power, undefined names at run time)
    /// come back as `Err` so the caller can warn and skip the pattern.
    #[inline]
    pub fn eval(&self, e: &Expr, env: &dyn Env) -> Result<f64, CalError> {
        self.eval_fn(e, env, &[])
    }

    /// Evaluate with call arguments (for expressions from [`CalLibrary::compile_function`]).
    #[inline]
    pub fn eval_fn(&self, e: &Expr, env: &dyn Env, args: &[f64]) -> Result<f64, CalError> {
        STATE.with(|cell| match cell.try_borrow_mut() {
            Ok(mut st) => eval_one(e, env, args, &mut st),
            Err(_) => eval_one(e, env, args, &mut EvalState::default()),
        })
    }

    /// Evaluate several expressions for the same ray, like Radiance evaluates a
    /// `colorfunc`'s three expressions: the error state carries over from one to
    /// the next and is checked once at the end.
    pub fn eval_many(&self, es: &[Expr], env: &dyn Env, out: &mut [f64]) -> Result<(), CalError> {
        self.eval_many_with(es, env, &[], out)
    }

    fn eval_many_with(&self, es: &[Expr], env: &dyn Env, args: &[f64], out: &mut [f64]) -> Result<(), CalError> {
        let mut run = |st: &mut EvalState| -> Result<(), CalError> {
            let mut errno = 0u8;
            for (i, e) in es.iter().enumerate() {
                st.begin(&e.prog);
                let mut ctx = Ctx::new(&e.prog, env, args, st);
                ctx.errno = errno;
                let v = ctx.root(e.root);
                if let Some(m) = ctx.fatal() {
                    return Err(CalError(m));
                }
                errno = ctx.errno;
                if let Some(slot) = out.get_mut(i) {
                    *slot = v;
                }
            }
            errno_result(errno)
        };
        STATE.with(|cell| match cell.try_borrow_mut() {
            Ok(mut st) => run(&mut st),
            Err(_) => run(&mut EvalState::default()),
        })
    }

    /// Whether `name` (as seen from `file`'s context) has a definition.
    pub fn is_defined(&self, name: &str, file: Option<&Path>) -> bool {
        let mut n = self.names.clone_context_only();
        if let Some(f) = file {
            if f.as_os_str() != "." {
                n.set_context(&context_name(&f.to_string_lossy()));
            }
        }
        let mut lvl = 0;
        while let Some(q) = n.qualname(name, lvl) {
            if let Some(&id) = self.names.map.get(&q) {
                return self.names.slots[id as usize].def.is_some();
            }
            lvl += 1;
        }
        false
    }
}

/// One expression, as [`CalLibrary::eval_many`] does it for a single one.
#[inline]
fn eval_one(e: &Expr, env: &dyn Env, args: &[f64], st: &mut EvalState) -> Result<f64, CalError> {
    st.begin(&e.prog);
    let mut ctx = Ctx::new(&e.prog, env, args, st);
    let v = ctx.root(e.root);
    if let Some(m) = ctx.fatal() {
        return Err(CalError(m));
    }
    errno_result(ctx.errno)?;
    Ok(v)
}

#[inline]
fn errno_result(errno: u8) -> Result<(), CalError> {
    if errno != 0 {
        return Err(errno_error(errno));
    }
    Ok(())
}

#[cold]
fn errno_error(errno: u8) -> CalError {
    CalError(if errno == compile::EDOM { "compute error (domain error)" } else { "compute error (range error)" }.into())
}

impl Names {
    fn clone_context_only(&self) -> Names {
        let mut n = Names::new(self.libset, self.mode);
        n.context = self.context.clone();
        n
    }
}

#[cfg(test)]
mod tests;
