//! WGSL code generation: the functions a scene uses, compiled for the GPU.
//!
//! [`generate`] turns compiled expressions ([`Expr`], from [`CalLibrary::compile`]
//! or [`CalLibrary::compile_function`]) into one WGSL module: a shared prelude
//! (the [`CalEnv`](#the-calenv-struct) struct, Radiance's math library with its
//! error checks, `rand`, `noise3*`, `fnoise3`, `source_*`) plus one function per
//! item, named as given.
//!
//! # Calling the generated functions
//!
//! For an item `("skybr", &expr)` the module contains
//!
//! ```text
//! fn skybr(env: ptr<function, CalEnv>) -> f32        // like CalLibrary::eval
//! fn skybr_seq(env: ptr<function, CalEnv>) -> f32    // one step of CalLibrary::eval_many
//! ```
//!
//! Expressions from [`CalLibrary::compile_function`] (BRDF functions called with
//! values) take their call arguments after the env: `fn f(env, a0: f32, a1: f32, ...)`;
//! [`WgslCode::params`] says how many (the highest argument index the body uses,
//! plus one).
//!
//! The env is passed by pointer (it is written: error state); declare it as a
//! function-local `var env: CalEnv;` in the shader, fill it and call
//! `let v = skybr(&env);`.
//!
//! ## The `CalEnv` struct
//!
//! ```text
//! struct CalEnv {
//!     chan: array<f32, 37>,            // chan[n-1] = $n (see crate::CHANNEL_NAMES)
//!     arg: array<f32, CAL_MAX_ARGS>,   // arg[n-1] = arg(n), the primitive's real arguments
//!     nargs: u32,                      // arg(0)
//!     errno: u32,                      // Radiance's errno (CAL_EDOM = 1, CAL_ERANGE = 2)
//!     err: u32,                        // sticky failure bits (errno | CAL_EFATAL = 4)
//! }
//! ```
//!
//! Channels follow Radiance's `func.c` numbering (`$1..$27` = Dx Dy Dz Nx Ny Nz
//! Px Py Pz T Rdot S Tx Ty Tz Ix Iy Iz Jx Jy Jz Kx Ky Kz Ts Lu Lv), then the
//! extra material channels `$28..$37` = NxP NyP NzP RdotP CrP CgP CbP DxA DyA DzA
//! ([`crate::CHANNEL_NAMES`], [`crate::EXTRA_CHANNELS`]). Real arguments live in
//! a fixed-size array in the env (`CAL_MAX_ARGS`, default 32, see
//! [`WgslOptions::max_args`]); an `arg(n)` with a constant `n` above that limit
//! is refused by [`generate`], a computed one past `nargs` is a fatal error at
//! run time, as on the CPU.
//!
//! ## Errors
//!
//! The generated code reproduces the CPU evaluator's ([`crate::MathMode::Checked`])
//! error behaviour, Radiance's `errno` included: every library call resets
//! `errno`, a NaN or infinite library result sets it (`CAL_EDOM` / `CAL_ERANGE`)
//! and makes the value 0, division by zero sets `CAL_ERANGE` and yields the
//! denominator, a bad `select` index is `CAL_EDOM`; missing real arguments,
//! undefined names, bad `source_corr`/`source_phi` arguments set `CAL_EFATAL` in
//! `err` (value 0, evaluation goes on, as on the CPU).
//!
//! * `NAME(env)` starts with `errno = 0` and at the end ORs `errno` into
//!   `env.err`: `env.err != 0` exactly when [`CalLibrary::eval`] would return `Err`.
//! * `NAME_seq(env)` neither resets `errno` nor touches `env.err` for math
//!   errors: to evaluate a `colorfunc`'s three expressions like
//!   [`CalLibrary::eval_many`], set `env.errno = 0u`, call the three `_seq`
//!   functions, and fail if `env.errno != 0u || env.err != 0u`.
//!
//! Set `env.err = 0u` (and `errno`) before use; a zero-initialised `CalEnv` is ready.
//!
//! # Precision (f32)
//!
//! Constants are folded in f64 on the CPU (the compiler does this) and emitted as
//! f32 literals (values beyond the f32 range become ±`f32::MAX`). Arithmetic is
//! f32; the math library is our own (Cephes-style polynomials with Cody-Waite
//! argument reduction, not the WGSL builtins, whose specified accuracy is weak,
//! e.g. 4096 ULP for `atan`), relative error about 1e-7 for `exp log log10 sin cos
//! tan asin acos atan atan2 erf erfc`, integer powers by repeated multiplication.
//! Known differences from the f64 CPU evaluator:
//!
//! * results outside the f32 range are range errors (e.g. `exp(100)`), tiny ones flush to 0;
//! * `sin`/`cos`/`tan` lose accuracy for |x| > ~8000 (argument reduction);
//! * `x^y` for non-integer `y` has relative error ~1.2e-7 * (1 + |y ln x|);
//! * `rand(x)` is evaluated in double-f32 arithmetic (~48 bits) and matches the CPU
//!   (~1e-5) for the same f32 input, but it is chaotic: an argument computed in f32
//!   that differs from the f64 one by one ULP gives an unrelated value. Its
//!   error-free transformations are protected from drivers that re-associate float
//!   operations (Mesa's NIR does) by an opaque identity fed with `env.nargs >> 31`;
//!   a shader that makes `nargs` a compile-time constant lets the driver undo that;
//! * `fnoise3` is a step function on a 1/2000 grid (exact integer arithmetic here);
//!   an argument computed in f32 that lands within rounding of a grid line may pick the
//!   neighbouring step (differences up to ~1e-3, rare);
//! * `noise3x/y/z` are evaluated without the cancellation of the CPU's finite
//!   difference (exact polynomial differences), matching the CPU to ~1e-6;
//! * `noise3`, `fnoise3`: coordinates beyond |x| ~ 1e6 wrap differently;
//! * values of any expression near 0 have absolute errors of ~1e-7 times the size
//!   of the terms that cancelled; fractional parts (`mod`, `tri`, `frac`) or noise
//!   of computed coordinates, and trig of computed arguments, inherit the f32
//!   rounding of the argument (e.g. woodpat.cal's rings: ~4e-5 relative).
//!
//! Measured on lavapipe against the CPU evaluator (tests/wgsl_gpu.rs, 1000 random
//! rays per function, relative difference with an absolute floor of 0.1 x the
//! function's largest value): skybright.cal, perezlum.cal, source.cal, brick, rev,
//! weave, picture, winxmit, illum, aniso.cal and the library probes <= 1e-5 (most
//! ~2e-7); noise-based patterns <= 1e-4; error flags identical in every sample.
//!
//! # What is refused
//!
//! WGSL forbids recursion. Recursive functions whose recursion the compiler could
//! not unroll (arguments not constant; e.g. `weave.cal`'s `f_weave`) are unrolled
//! to [`WgslOptions::max_recursion`] nested calls (default 4); a deeper call sets
//! `CAL_EFATAL` and `CAL_EDEPTH` (err bits 4 and 8) at run time, so a driver can tell
//! "the GPU stopped short" (the CPU would have gone on) from an evaluation error.
//! With `max_recursion: 0` they are refused.
//!
//! [`generate`] returns `Err` naming the function (and its file and line) for
//! such recursion when `max_recursion` is 0, self-referential variables, rcalc's `in()`, expressions compiled in
//! [`crate::MathMode::Lenient`] mode, channels above `$37`, constant `arg(n)`
//! beyond [`WgslOptions::max_args`], NaN constants, and item names that are not
//! usable WGSL identifiers.
//!
//! Out-of-line (non-recursive) function calls, which the compiler emits only when
//! its inlining budget is exhausted, are supported, with their arguments evaluated
//! eagerly (the CPU evaluates them lazily; this only matters for error flags of
//! unused arguments).

use crate::compile::{Node, NodeId, Program};
use crate::lib_fns::LibFn;
use crate::{CalError, CalLibrary, Expr};
use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;

/// Rounds of a tail-recursive function's loop before the GPU gives up (CAL_EDEPTH).
const TAIL_ROUNDS: u32 = 256;

const PRELUDE: &str = include_str!("wgsl/prelude.wgsl");
const RAND: &str = include_str!("wgsl/rand.wgsl");
const NOISE: &str = include_str!("wgsl/noise.wgsl");
const SOURCE: &str = include_str!("wgsl/source.wgsl");

/// Generated WGSL: the prelude plus one function per item.
#[derive(Clone, Debug, Default)]
pub struct WgslCode {
    /// Complete WGSL module text (no entry points, no bindings): append your
    /// shader code, or paste it in front of it.
    pub source: String,
    /// The function names, one per item, in item order (as given).
    pub functions: Vec<String>,
    /// Number of `f32` call arguments each function takes after `env`
    /// (non-zero only for expressions from [`CalLibrary::compile_function`]).
    pub params: Vec<usize>,
    /// Capacity of `CalEnv.arg` (`CAL_MAX_ARGS`).
    pub max_args: u32,
}

/// Options of [`generate_with`].
#[derive(Clone, Debug)]
pub struct WgslOptions {
    /// Capacity of `CalEnv.arg` (real arguments a primitive may pass); default 32.
    pub max_args: u32,
    /// Recursive functions the compiler could not unroll (their arguments are not
    /// constant) are unrolled to this many nested calls; a deeper call sets
    /// `CAL_EFATAL | CAL_EDEPTH` at run time (value 0). 0 refuses such functions with an `Err`
    /// naming the function and its file. Default 4. Drivers inline everything: each level multiplies the code by the number of recursive call sites, so keep this small.
    pub max_recursion: u32,
    /// Count each round of a tail-recursion loop in `work`, a `var<private> work: u32`
    /// the including shader declares (candela's kernel counts every loop iteration for
    /// its dispatch budget on llvmpipe). Default false.
    pub count_work: bool,
}

impl Default for WgslOptions {
    fn default() -> Self {
        WgslOptions { max_args: 32, max_recursion: 4, count_work: false }
    }
}

/// Generate WGSL for `items` (`(wgsl_function_name, expression)`) with default
/// options. See the [module documentation](self) for the calling convention,
/// error semantics and precision.
pub fn generate(lib: &CalLibrary, items: &[(&str, &Expr)]) -> Result<WgslCode, CalError> {
    generate_with(lib, items, &WgslOptions::default())
}

/// [`generate`] with options.
pub fn generate_with(lib: &CalLibrary, items: &[(&str, &Expr)], opts: &WgslOptions) -> Result<WgslCode, CalError> {
    if opts.max_args == 0 || opts.max_args > 4096 {
        return Err(CalError("WGSL: max_args must be 1..=4096".into()));
    }
    let mut names = HashSet::new();
    for (n, _) in items {
        check_ident(n)?;
        for v in [n.to_string(), format!("{n}_seq")] {
            if !names.insert(v.clone()) {
                return Err(CalError(format!("WGSL: function name \"{v}\" used twice")));
            }
        }
    }
    let mut body = String::new();
    let mut uses = Uses::default();
    let mut params = Vec::new();
    for (i, (name, e)) in items.iter().enumerate() {
        let mut g = ItemGen::new(lib, e.program(), i, name, opts, &mut uses);
        let text = g.item(e.root_id())?;
        params.push(g.ninputs);
        body.push_str(&text);
    }
    let mut source = PRELUDE.replace("@MAXARGS@", &opts.max_args.to_string());
    if uses.rand {
        source.push('\n');
        source.push_str(RAND);
    }
    if uses.noise {
        source.push('\n');
        source.push_str(NOISE);
    }
    if uses.source {
        source.push('\n');
        source.push_str(SOURCE);
    }
    source.push_str("\n// ---- generated functions ----\n");
    source.push_str(&body);
    Ok(WgslCode {
        source,
        functions: items.iter().map(|(n, _)| n.to_string()).collect(),
        params,
        max_args: opts.max_args,
    })
}

const RESERVED: &[&str] = &[
    "alias", "break", "case", "const", "const_assert", "continue", "continuing", "default", "diagnostic", "discard",
    "else", "enable", "false", "fn", "for", "if", "let", "loop", "override", "requires", "return", "struct", "switch",
    "true", "var", "while", "NULL", "Self", "abstract", "active", "alignas", "alignof", "as", "asm", "asm_fragment",
    "async", "attribute", "auto", "await", "become", "binding_array", "cast", "catch", "class", "co_await",
    "co_return", "co_yield", "coherent", "column_major", "common", "compile", "compile_fragment", "concept",
    "const_cast", "consteval", "constexpr", "constinit", "crate", "debugger", "decltype", "delete", "demote",
    "demote_to_helper", "do", "dynamic_cast", "enum", "explicit", "export", "extends", "extern", "external",
    "fallthrough", "filter", "final", "finally", "friend", "from", "fxgroup", "get", "goto", "groupshared",
    "highp", "impl", "implements", "import", "inline", "instanceof", "interface", "layout", "lowp", "macro",
    "macro_rules", "match", "mediump", "meta", "mod", "module", "move", "mut", "mutable", "namespace", "new", "nil",
    "noexcept", "noinline", "nointerpolation", "non_coherent", "noncoherent", "noperspective", "null", "nullptr",
    "of", "operator", "package", "packoffset", "partition", "pass", "patch", "pixelfragment", "precise",
    "precision", "premerge", "priv", "protected", "pub", "public", "readonly", "ref", "regardless", "register",
    "reinterpret_cast", "require", "resource", "restrict", "self", "set", "shared", "sizeof", "smooth", "snorm",
    "static", "static_assert", "static_cast", "std", "subroutine", "super", "target", "template", "this",
    "thread_local", "throw", "trait", "try", "type", "typedef", "typeid", "typename", "typeof", "union", "unless",
    "unorm", "unsafe", "unsized", "use", "using", "varying", "virtual", "volatile", "wgsl", "where", "with",
    "writeonly", "yield", "f32", "f16", "i32", "u32", "bool", "vec2", "vec3", "vec4", "mat2x2", "mat3x3", "mat4x4",
    "array", "ptr", "atomic", "sampler", "main", "env",
];

/// Builtin WGSL function names that generated items must not shadow.
const BUILTINS: &[&str] = &[
    "abs", "acos", "acosh", "all", "any", "asin", "asinh", "atan", "atan2", "atanh", "bitcast", "ceil", "clamp",
    "cos", "cosh", "cross", "degrees", "determinant", "distance", "dot", "exp", "exp2", "floor", "fma", "fract",
    "frexp", "inverseSqrt", "ldexp", "length", "log", "log2", "max", "min", "mix", "modf", "normalize", "pow",
    "radians", "reflect", "refract", "round", "select", "sign", "sin", "sinh", "smoothstep", "sqrt", "step", "tan",
    "tanh", "transpose", "trunc",
];

fn check_ident(n: &str) -> Result<(), CalError> {
    let bad = |why: &str| Err(CalError(format!("WGSL: function name \"{n}\" {why}")));
    let mut cs = n.chars();
    match cs.next() {
        Some(c) if c.is_ascii_alphabetic() || c == '_' => {}
        _ => return bad("is not a WGSL identifier"),
    }
    if !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') || n == "_" || n.starts_with("__") {
        return bad("is not a WGSL identifier");
    }
    if n.starts_with("cal_") || n.starts_with("CAL_") || n == "CalEnv" {
        return bad("uses the reserved prefix cal_");
    }
    if RESERVED.contains(&n) || BUILTINS.contains(&n) {
        return bad("is a WGSL keyword or builtin");
    }
    Ok(())
}

#[derive(Default)]
struct Uses {
    rand: bool,
    noise: bool,
    source: bool,
}

/// How a cached (lazily evaluated, memoised) node is generated.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Memo {
    /// Evaluated at most once statically: code inlined at the reference.
    Inline,
    /// Helper function with a per-invocation cache (private variables).
    Helper,
    /// Local of an out-of-line function referenced several times: function-local cache.
    FrameLocal,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Fr {
    Global,
    Func(u32),
}

/// A WGSL expression without side effects (safe to evaluate later).
struct Val(String);

/// Statements being generated plus which cached nodes are known to be computed.
struct Block {
    code: String,
    indent: usize,
    done: HashSet<NodeId>,
}

impl Block {
    fn new(indent: usize) -> Self {
        Block { code: String::new(), indent, done: HashSet::new() }
    }
    fn sub(&self) -> Block {
        Block { code: String::new(), indent: self.indent + 1, done: self.done.clone() }
    }
    fn line(&mut self, s: &str) {
        for _ in 0..self.indent {
            self.code.push_str("    ");
        }
        self.code.push_str(s);
        self.code.push('\n');
    }
    fn append(&mut self, b: &Block) {
        self.code.push_str(&b.code);
    }
}

fn is_simple(s: &str) -> bool {
    s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.')
        || (s.starts_with("(-") && s[2..s.len() - 1].chars().all(|c| c.is_ascii_alphanumeric() || c == '.'))
        || (s.starts_with("(*env).chan[") && s.len() < 20)
}

/// f32 literal for a folded constant.
fn lit(v: f64) -> Result<String, String> {
    if v.is_nan() {
        return Err("NaN constant".into());
    }
    let mut f = v as f32;
    if !f.is_finite() {
        f = if v > 0.0 { f32::MAX } else { -f32::MAX };
    }
    let mut s = format!("{:?}", f.abs());
    if !s.contains('.') && !s.contains('e') {
        s.push_str(".0");
    }
    s.push('f');
    if f.is_sign_negative() {
        Ok(format!("(-{s})"))
    } else {
        Ok(s)
    }
}

struct ItemGen<'a> {
    lib: &'a CalLibrary,
    prog: &'a Program,
    name: &'a str,
    pre: String,
    max_args: u32,
    uses: &'a mut Uses,
    kind: HashMap<NodeId, Memo>,
    helpers_done: HashSet<NodeId>,
    helpers_busy: HashSet<NodeId>,
    helper_order: Vec<NodeId>,
    funcs_done: HashSet<(u32, u32)>,
    funcs_busy: Vec<u32>,
    /// While a tail-recursive function is generated as a loop: the function and the
    /// self-calls in tail position (each becomes "next arguments, go round again").
    tail: Option<(u32, HashSet<NodeId>)>,
    max_rec: u32,
    count_work: bool,
    /// Text of helper functions and out-of-line functions.
    fns: String,
    /// Declarations of function-local caches of the out-of-line function being generated.
    frame_decls: Vec<String>,
    ninputs: usize,
    tmp: usize,
}

impl<'a> ItemGen<'a> {
    fn new(
        lib: &'a CalLibrary,
        prog: &'a Program,
        idx: usize,
        name: &'a str,
        opts: &WgslOptions,
        uses: &'a mut Uses,
    ) -> Self {
        ItemGen {
            lib,
            prog,
            name,
            pre: format!("cal_i{idx}_"),
            max_args: opts.max_args,
            uses,
            kind: HashMap::new(),
            helpers_done: HashSet::new(),
            helpers_busy: HashSet::new(),
            helper_order: Vec::new(),
            funcs_done: HashSet::new(),
            max_rec: opts.max_recursion,
            count_work: opts.count_work,
            funcs_busy: Vec::new(),
            tail: None,
            fns: String::new(),
            frame_decls: Vec::new(),
            ninputs: 0,
            tmp: 0,
        }
    }

    fn lit(&self, v: f64) -> Result<Val, CalError> {
        lit(v).map(Val).map_err(|m| self.err(&m))
    }

    fn err(&self, m: &str) -> CalError {
        CalError(format!("WGSL: {}: {m}", self.name))
    }

    /// Where a function of the program was defined ("file, line N").
    fn origin(&self, fname: &str) -> String {
        let names = self.lib.names();
        names
            .map
            .get(fname)
            .and_then(|&s| names.slots.get(s as usize))
            .and_then(|s| s.def.as_ref())
            .map(|d| d.origin.clone())
            .unwrap_or_else(|| "unknown file".into())
    }

    fn node(&self, id: NodeId) -> Result<Node, CalError> {
        self.prog.nodes.get(id as usize).copied().ok_or_else(|| self.err("bad node reference"))
    }
    fn pool(&self, s: u32, n: u32) -> Result<Vec<NodeId>, CalError> {
        self.prog
            .pool
            .get(s as usize..(s + n) as usize)
            .map(|p| p.to_vec())
            .ok_or_else(|| self.err("bad argument pool"))
    }

    fn children(&self, n: Node) -> Result<Vec<NodeId>, CalError> {
        self.prog.operands(n).ok_or_else(|| self.err("bad argument pool"))
    }

    /// Decide how each cached node is generated (reference counts, frames).
    fn analyse(&mut self, root: NodeId) -> Result<(), CalError> {
        let mut refs: HashMap<NodeId, u32> = HashMap::new();
        let mut in_func: HashSet<NodeId> = HashSet::new();
        let mut frame_of: HashMap<NodeId, Fr> = HashMap::new();
        let mut seen: HashSet<(NodeId, bool)> = HashSet::new();
        let mut funcs_seen: HashSet<u32> = HashSet::new();
        let mut stack: Vec<(NodeId, Fr)> = vec![(root, Fr::Global)];
        while let Some((id, fr)) = stack.pop() {
            let n = self.node(id)?;
            // bodies of cached nodes and functions, visited once
            match n {
                Node::Var(_, body)
                    if seen.insert((id, false)) => {
                        stack.push((body, Fr::Global));
                    }
                Node::Local(_, def) => {
                    frame_of.insert(id, fr);
                    if seen.insert((id, false)) {
                        stack.push((def, fr));
                    }
                }
                Node::Call(f, _)
                    if funcs_seen.insert(f) => {
                        if let Some(func) = self.prog.funcs.get(f as usize) {
                            stack.push((func.body, Fr::Func(f)));
                        }
                    }
                _ => {}
            }
            for c in self.children(n)? {
                if matches!(self.node(c)?, Node::Var(..) | Node::Local(..)) {
                    *refs.entry(c).or_insert(0) += 1;
                    if matches!(fr, Fr::Func(_)) {
                        in_func.insert(c);
                    }
                }
                stack.push((c, fr));
            }
        }
        if matches!(self.node(root)?, Node::Var(..) | Node::Local(..)) {
            *refs.entry(root).or_insert(0) += 1;
        }
        for (&id, &r) in &refs {
            let n = self.node(id)?;
            let k = match n {
                Node::Local(..) if matches!(frame_of.get(&id), Some(Fr::Func(_))) => {
                    if r <= 1 {
                        Memo::Inline
                    } else {
                        Memo::FrameLocal
                    }
                }
                _ => {
                    if r <= 1 && !in_func.contains(&id) {
                        Memo::Inline
                    } else {
                        Memo::Helper
                    }
                }
            };
            self.kind.insert(id, k);
        }
        Ok(())
    }

    fn t(&mut self) -> String {
        self.tmp += 1;
        format!("t{}", self.tmp)
    }

    /// Make `v` a name (or literal) so it can be used several times.
    fn name(&mut self, b: &mut Block, v: Val) -> String {
        if is_simple(&v.0) {
            return v.0;
        }
        let t = self.t();
        b.line(&format!("let {t} = {};", v.0));
        t
    }

    /// A side-effecting call: evaluate it now.
    fn call(&mut self, b: &mut Block, s: String) -> Val {
        let t = self.t();
        b.line(&format!("let {t} = {s};"));
        Val(t)
    }

    fn item(&mut self, root: NodeId) -> Result<String, CalError> {
        if !self.prog.checked {
            return Err(self.err("only MathMode::Checked expressions can be compiled for the GPU"));
        }
        self.analyse(root)?;
        let mut b = Block::new(1);
        let v = self.ex(&mut b, root, Fr::Global)?;
        let v = self.name(&mut b, v);
        let pre = self.pre.clone();
        let mut out = String::new();
        for k in 0..self.ninputs {
            let _ = writeln!(out, "var<private> {pre}in{k}: f32;");
        }
        for id in &self.helper_order {
            let _ = writeln!(out, "var<private> {pre}m{id}: bool;");
            let _ = writeln!(out, "var<private> {pre}v{id}: f32;");
        }
        out.push_str(&self.fns);
        let params: String = (0..self.ninputs).map(|k| format!(", a{k}: f32")).collect();
        let args: String = (0..self.ninputs).map(|k| format!(", a{k}")).collect();
        let name = self.name;
        let _ = writeln!(out, "/// `{name}`: one step of eval_many (errno carried over, not checked).");
        let _ = writeln!(out, "fn {name}_seq(env: ptr<function, CalEnv>{params}) -> f32 {{");
        for k in 0..self.ninputs {
            let _ = writeln!(out, "    {pre}in{k} = a{k};");
        }
        for id in &self.helper_order {
            let _ = writeln!(out, "    {pre}m{id} = false;");
        }
        out.push_str(&b.code);
        let _ = writeln!(out, "    return {v};\n}}");
        let _ = writeln!(out, "/// `{name}`: like CalLibrary::eval; failure sets env.err.");
        let _ = writeln!(out, "fn {name}(env: ptr<function, CalEnv>{params}) -> f32 {{");
        let _ = writeln!(out, "    (*env).errno = 0u;");
        let _ = writeln!(out, "    let v = {name}_seq(env{args});");
        let _ = writeln!(out, "    (*env).err |= (*env).errno;");
        let _ = writeln!(out, "    return v;\n}}\n");
        Ok(out)
    }

    fn ex(&mut self, b: &mut Block, id: NodeId, fr: Fr) -> Result<Val, CalError> {
        stacker::maybe_grow(64 << 10, 8 << 20, || self.ex_inner(b, id, fr))
    }

    fn ex_inner(&mut self, b: &mut Block, id: NodeId, fr: Fr) -> Result<Val, CalError> {
        let n = self.node(id)?;
        Ok(match n {
            Node::Num(v) => self.lit(v)?,
            Node::RNum(v) => {
                b.line("(*env).errno = 0u;");
                self.lit(v)?
            }
            Node::Chan(c) => {
                if !(1..=37).contains(&c) {
                    return Err(self.err(&format!("channel ${c} is not available on the GPU")));
                }
                Val(format!("(*env).chan[{}]", c - 1))
            }
            Node::Var(_, body) => self.memo(b, id, body, Fr::Global)?,
            Node::Local(_, def) => self.memo(b, id, def, fr)?,
            Node::Param(i) => match fr {
                Fr::Func(_) => Val(format!("p{i}")),
                Fr::Global => return Err(self.err("parameter outside a function")),
            },
            Node::Input(i) => {
                self.ninputs = self.ninputs.max(i as usize + 1);
                Val(format!("{}in{i}", self.pre))
            }
            Node::Neg(a) => {
                let x = self.ex(b, a, fr)?;
                self.pure(b, format!("(-{})", x.0))
            }
            Node::Add(x, y) | Node::Sub(x, y) | Node::Mul(x, y) => {
                let op = match n {
                    Node::Add(..) => "+",
                    Node::Sub(..) => "-",
                    _ => "*",
                };
                let a = self.ex(b, x, fr)?;
                let c = self.ex(b, y, fr)?;
                self.pure(b, format!("({} {op} {})", a.0, c.0))
            }
            Node::Div(x, y) => {
                let d = self.ex(b, y, fr)?;
                let d = self.name(b, d);
                let mut sb = b.sub();
                let num = self.ex(&mut sb, x, fr)?;
                let t = self.t();
                if sb.code.is_empty() {
                    b.line(&format!("if (cal_divz({d})) {{ (*env).errno = 2u; }}"));
                    b.line(&format!("let {t} = select({} / {d}, {d}, cal_divz({d}));", num.0));
                } else {
                    b.line(&format!("var {t}: f32;"));
                    b.line(&format!("if (cal_divz({d})) {{"));
                    b.line("    (*env).errno = 2u;");
                    b.line(&format!("    {t} = {d};"));
                    b.line("} else {");
                    sb.line(&format!("{t} = {} / {d};", num.0));
                    b.append(&sb);
                    b.line("}");
                }
                Val(t)
            }
            Node::Pow(x, y) => {
                b.line("(*env).errno = 0u;");
                let yc = match self.node(y)? {
                    Node::Num(v) => Some(v),
                    _ => None,
                };
                let yv = self.ex(b, y, fr)?;
                let xv = self.ex(b, x, fr)?;
                let s = match yc {
                    Some(c) if c == 1.0 => format!("cal_end(env, {})", xv.0),
                    Some(c) if c == 2.0 => {
                        let xn = self.name(b, xv);
                        format!("cal_end(env, {xn} * {xn})")
                    }
                    Some(c) if c == 0.5 => format!("cal_sqrt(env, {})", xv.0),
                    Some(c) if c == -1.0 => format!("cal_end(env, 1.0 / {})", xv.0),
                    _ => format!("cal_pow(env, {}, {})", xv.0, yv.0),
                };
                self.call(b, s)
            }
            Node::Un(lib, a) => {
                b.line("(*env).errno = 0u;");
                let x = self.ex(b, a, fr)?;
                let f = match lib {
                    LibFn::Rand => {
                        self.uses.rand = true;
                        "cal_rand"
                    }
                    LibFn::Floor => "cal_floor",
                    LibFn::Ceil => "cal_ceil",
                    LibFn::Sqrt => "cal_sqrt",
                    LibFn::Sin => "cal_sin",
                    LibFn::Cos => "cal_cos",
                    LibFn::Tan => "cal_tan",
                    LibFn::Asin => "cal_asin",
                    LibFn::Acos => "cal_acos",
                    LibFn::Atan => "cal_atan",
                    LibFn::Exp => "cal_exp",
                    LibFn::Log => "cal_log",
                    LibFn::Log10 => "cal_log10",
                    LibFn::Erf => "cal_erf",
                    LibFn::Erfc => "cal_erfc",
                    other => return Err(self.err(&format!("{}() is not supported on the GPU", other.name()))),
                };
                self.call(b, format!("{f}(env, {})", x.0))
            }
            Node::Atan2(y, x) => {
                b.line("(*env).errno = 0u;");
                let xv = self.ex(b, x, fr)?;
                let yv = self.ex(b, y, fr)?;
                self.call(b, format!("cal_atan2(env, {}, {})", yv.0, xv.0))
            }
            Node::If(c, x, y) => {
                b.line("(*env).errno = 0u;");
                let cv = self.ex(b, c, fr)?;
                let t = self.t();
                b.line(&format!("var {t}: f32;"));
                b.line(&format!("if ({} > 0.0) {{", cv.0));
                let mut sa = b.sub();
                let va = self.ex(&mut sa, x, fr)?;
                sa.line(&format!("{t} = {};", va.0));
                b.append(&sa);
                b.line("} else {");
                let mut sc = b.sub();
                let vc = self.ex(&mut sc, y, fr)?;
                sc.line(&format!("{t} = {};", vc.0));
                b.append(&sc);
                b.line("}");
                b.done = sa.done.intersection(&sc.done).copied().collect();
                self.call(b, format!("cal_end(env, {t})"))
            }
            Node::Wrap(a) => {
                b.line("(*env).errno = 0u;");
                let x = self.ex(b, a, fr)?;
                self.call(b, format!("cal_end(env, {})", x.0))
            }
            Node::Select(s, cnt) => {
                let args = self.pool(s, cnt)?;
                b.line("(*env).errno = 0u;");
                let a0 = self.ex(b, args[0], fr)?;
                let k = self.t();
                let t = self.t();
                b.line(&format!("let {k} = cal_sel({}, {cnt});", a0.0));
                b.line(&format!("var {t}: f32;"));
                b.line(&format!("switch {k} {{"));
                b.line("    case -1: { (*env).errno = 1u; }");
                b.line("    case -2: { (*env).err |= 4u; }");
                b.line(&format!("    case 0: {{ {t} = {}; }}", self.lit(f64::from(cnt - 1))?.0));
                for (i, &a) in args.iter().enumerate().skip(1) {
                    let mut sb = b.sub();
                    sb.indent += 1;
                    let v = self.ex(&mut sb, a, fr)?;
                    sb.line(&format!("{t} = {};", v.0));
                    b.line(&format!("    case {i}: {{"));
                    b.append(&sb);
                    b.line("    }");
                }
                b.line("    default: { }");
                b.line("}");
                // the error cases compute nothing: what is known stays as before
                self.call(b, format!("cal_end(env, {t})"))
            }
            Node::Min(s, cnt) | Node::Max(s, cnt) => {
                let is_max = matches!(n, Node::Max(..));
                let args = self.pool(s, cnt)?;
                b.line("(*env).errno = 0u;");
                let first = self.ex(b, args[0], fr)?;
                let m = self.t();
                b.line(&format!("var {m} = {};", first.0));
                for &a in args[1..].iter().rev() {
                    let v = self.ex(b, a, fr)?;
                    let v = self.name(b, v);
                    let cmp = if is_max { ">" } else { "<" };
                    b.line(&format!("{m} = select({v}, {m}, {m} {cmp} {v});"));
                }
                self.call(b, format!("cal_end(env, {m})"))
            }
            Node::Noise(lib, s) => {
                self.uses.noise = true;
                let args = self.pool(s, 3)?;
                b.line("(*env).errno = 0u;");
                let mut v = Vec::new();
                for a in args {
                    let x = self.ex(b, a, fr)?;
                    v.push(self.name(b, x));
                }
                let f = match lib {
                    LibFn::Noise3 => format!("cal_perlin({}, {}, {})", v[0], v[1], v[2]),
                    LibFn::Noise3x => format!("cal_noise3d({}, {}, {}, 0)", v[0], v[1], v[2]),
                    LibFn::Noise3y => format!("cal_noise3d({}, {}, {}, 1)", v[0], v[1], v[2]),
                    LibFn::Noise3z => format!("cal_noise3d({}, {}, {}, 2)", v[0], v[1], v[2]),
                    _ => format!("cal_fnoise3({}, {}, {})", v[0], v[1], v[2]),
                };
                self.call(b, format!("cal_end(env, {f})"))
            }
            Node::Arg(a) => {
                b.line("(*env).errno = 0u;");
                let c = match self.node(a)? {
                    Node::Num(v) | Node::RNum(v) => Some(v),
                    _ => None,
                };
                match c {
                    Some(v) => {
                        let k = crate::lib_fns::c_int(v + 0.5) as i64;
                        if k < 1 {
                            self.call(b, "cal_end(env, f32((*env).nargs))".into())
                        } else if k as u64 > u64::from(self.max_args) {
                            return Err(self.err(&format!(
                                "arg({k}) is beyond the GPU limit of {} real arguments (WgslOptions::max_args)",
                                self.max_args
                            )));
                        } else {
                            self.call(b, format!("cal_arg(env, {k}u)"))
                        }
                    }
                    None => {
                        let x = self.ex(b, a, fr)?;
                        self.call(b, format!("cal_argd(env, {})", x.0))
                    }
                }
            }
            Node::SourceCorr(a, k) => {
                self.uses.source = true;
                b.line("(*env).errno = 0u;");
                let av = self.ex(b, a, fr)?;
                let adj = self.t();
                let t = self.t();
                b.line(&format!("let {adj} = cal_source_adj(env, {});", av.0));
                b.line(&format!("var {t} = 0.0;"));
                b.line(&format!("if (!({adj} <= 0.0)) {{"));
                let mut sb = b.sub();
                let kv = self.ex(&mut sb, k, fr)?;
                sb.line(&format!("{t} = cal_source_corr(env, {adj}, cal_cint_half({}));", kv.0));
                b.append(&sb);
                b.line("}");
                self.call(b, format!("cal_end(env, {t})"))
            }
            Node::SourceAngle(phi, a) => {
                self.uses.source = true;
                b.line("(*env).errno = 0u;");
                if phi {
                    let x = self.ex(b, a, fr)?;
                    self.call(b, format!("cal_end(env, cal_source_phi(env, {}))", x.0))
                } else {
                    self.call(b, "cal_end(env, cal_source_theta(env))".into())
                }
            }
            Node::In(_) => return Err(self.err("in() (rcalc) is not supported on the GPU")),
            Node::Call(f, s) => {
                let func = self.prog.funcs.get(f as usize).ok_or_else(|| self.err("bad function"))?.clone();
                let args = self.pool(s, func.nparams)?;
                let mut vs = Vec::new();
                for a in args {
                    let x = self.ex(b, a, fr)?;
                    vs.push(self.name(b, x));
                }
                if let Some((tf, calls)) = &self.tail {
                    if *tf == f && calls.contains(&id) && matches!(fr, Fr::Func(g) if g == f) {
                        // a tail self-call of the loop being generated: its arguments are
                        // the next round's parameters (gen_func); the value is unused
                        for (k, v) in vs.iter().enumerate() {
                            b.line(&format!("n{k} = {v};"));
                        }
                        b.line("tail_ = true;");
                        return Ok(Val("0.0f".into()));
                    }
                }
                let level = self.funcs_busy.iter().filter(|&&g| g == f).count() as u32;
                if level > 0 && level >= self.max_rec {
                    if self.max_rec == 0 {
                        return Err(CalError(format!(
                            "WGSL: {}: function {}() ({}) is recursive and its recursion could not be \
                             unrolled; WGSL has no recursion",
                            self.name,
                            func.name,
                            self.origin(&func.name)
                        )));
                    }
                    b.line("(*env).err |= 12u; // CAL_EFATAL | CAL_EDEPTH: recursion deeper than WgslOptions::max_recursion");
                    return Ok(Val("0.0f".into()));
                }
                self.gen_func(f, level)?;
                let list: String = vs.iter().map(|v| format!(", {v}")).collect();
                self.call(b, format!("{}f{f}_{level}(env{list})", self.pre))
            }
            Node::Fatal(_) => {
                b.line("(*env).err |= 4u;");
                Val("0.0f".into())
            }
        })
    }

    /// A side-effect-free expression; spilled to a `let` when it gets long.
    fn pure(&mut self, b: &mut Block, s: String) -> Val {
        if s.len() > 160 {
            let t = self.t();
            b.line(&format!("let {t} = {s};"));
            Val(t)
        } else {
            Val(s)
        }
    }

    fn memo(&mut self, b: &mut Block, id: NodeId, body: NodeId, fr: Fr) -> Result<Val, CalError> {
        let kind = self.kind.get(&id).copied().unwrap_or(Memo::Helper);
        let pre = self.pre.clone();
        match kind {
            Memo::Inline => self.ex(b, body, fr),
            Memo::Helper => {
                // a cached variable, evaluated here unless already (module-level memo
                // flag, reset per evaluation). Emitted in place rather than as a getter
                // function: drivers inline every call anyway, and here the variables this
                // block already computed are plain reads inside it (a getter's body had
                // to test for every variable it uses: rt_trans's aniso.cal through
                // rayinit.cal's chained variables was 34k inlined lines, see docs/gpu.md)
                if b.done.contains(&id) {
                    return Ok(Val(format!("{pre}v{id}")));
                }
                if !self.helpers_busy.insert(id) {
                    return Err(self.err("a variable refers to itself (cannot be evaluated on the GPU)"));
                }
                if self.helpers_done.insert(id) {
                    self.helper_order.push(id);
                }
                b.line(&format!("if (!{pre}m{id}) {{"));
                let mut sb = b.sub();
                let v = self.ex(&mut sb, body, Fr::Global);
                self.helpers_busy.remove(&id);
                let v = v?;
                sb.line(&format!("{pre}v{id} = {};", v.0));
                sb.line(&format!("{pre}m{id} = true;"));
                b.append(&sb);
                b.line("}");
                b.done.insert(id);
                Ok(Val(format!("{pre}v{id}")))
            }
            Memo::FrameLocal => {
                if b.done.contains(&id) {
                    return Ok(Val(format!("l{id}")));
                }
                let decl = format!("var l{id}: f32;");
                if !self.frame_decls.contains(&decl) {
                    self.frame_decls.push(decl);
                    self.frame_decls.push(format!("var ml{id} = false;"));
                }
                b.line(&format!("if (!ml{id}) {{"));
                let mut sb = b.sub();
                let v = self.ex(&mut sb, body, fr)?;
                sb.line(&format!("l{id} = {};", v.0));
                sb.line(&format!("ml{id} = true;"));
                b.append(&sb);
                b.line("}");
                b.done.insert(id);
                Ok(Val(format!("l{id}")))
            }
        }
    }

    /// The self-calls of function `f` if every one reachable from its body is in tail
    /// position (reached through `if` branches only), else `None`.
    fn tail_calls(&self, f: u32, body: NodeId) -> Result<Option<HashSet<NodeId>>, CalError> {
        let mut tails = HashSet::new();
        let mut stack = vec![body];
        while let Some(id) = stack.pop() {
            match self.node(id)? {
                Node::If(_, x, y) => { stack.push(x); stack.push(y); }
                Node::Call(g, _) if g == f => { tails.insert(id); }
                _ => {}
            }
        }
        if tails.is_empty() {
            return Ok(None);
        }
        // every self-call reachable in the function's frame (not through globals)
        let mut seen = HashSet::new();
        let mut stack = vec![body];
        while let Some(id) = stack.pop() {
            if !seen.insert(id) {
                continue;
            }
            let n = self.node(id)?;
            match n {
                Node::Var(..) => continue,
                Node::Call(g, _) if g == f && !tails.contains(&id) => return Ok(None),
                _ => {}
            }
            stack.extend(self.children(n)?);
        }
        Ok(Some(tails))
    }

    fn gen_func(&mut self, f: u32, level: u32) -> Result<(), CalError> {
        if self.funcs_done.contains(&(f, level)) {
            return Ok(());
        }
        let func = self.prog.funcs.get(f as usize).ok_or_else(|| self.err("bad function"))?.clone();
        // tail recursion (weave.cal's f_weave): one loop instead of nested copies, which
        // drivers would inline into code exponential in the depth
        let tails = if level == 0 && self.tail.is_none() { self.tail_calls(f, func.body)? } else { None };
        let looped = tails.is_some();
        let saved_tail = if looped { self.tail.replace((f, tails.unwrap_or_default())) } else { None };
        self.funcs_busy.push(f);
        let saved = std::mem::take(&mut self.frame_decls);
        let mut b = Block::new(if looped { 2 } else { 1 });
        let v = self.ex(&mut b, func.body, Fr::Func(f));
        let decls = std::mem::replace(&mut self.frame_decls, saved);
        self.funcs_busy.pop();
        if looped {
            self.tail = saved_tail;
        }
        let v = v?;
        let v = self.name(&mut b, v);
        let pn = if looped { "q" } else { "p" };
        let params: String = (0..func.nparams).map(|k| format!(", {pn}{k}: f32")).collect();
        let mut out = String::new();
        let _ = writeln!(out, "// {}() ({}), nesting level {level}{}", func.name, self.origin(&func.name),
            if looped { ", tail recursion as a loop" } else { "" });
        let _ = writeln!(out, "fn {}f{f}_{level}(env: ptr<function, CalEnv>{params}) -> f32 {{", self.pre);
        if looped {
            for k in 0..func.nparams {
                let _ = writeln!(out, "    var p{k} = q{k};\n    var n{k}: f32;");
            }
            let _ = writeln!(out, "    var res_ = 0.0f;");
            let _ = writeln!(out, "    for (var rec_ = 0u; ; rec_++) {{");
            let _ = writeln!(out, "        if (rec_ >= {TAIL_ROUNDS}u) {{ (*env).err |= 12u; break; }} // CAL_EFATAL | CAL_EDEPTH: recursion deeper than the loop's rounds");
            if self.count_work {
                let _ = writeln!(out, "        work++;");
            }
            let _ = writeln!(out, "        var tail_ = false;");
            for d in decls {
                let _ = writeln!(out, "        {d}");
            }
            out.push_str(&b.code);
            let _ = writeln!(out, "        if (!tail_) {{ res_ = {v}; break; }}");
            for k in 0..func.nparams {
                let _ = writeln!(out, "        p{k} = n{k};");
            }
            let _ = writeln!(out, "    }}\n    return res_;\n}}");
        } else {
            for d in decls {
                let _ = writeln!(out, "    {d}");
            }
            out.push_str(&b.code);
            let _ = writeln!(out, "    return {v};\n}}");
        }
        self.fns.push_str(&out);
        self.funcs_done.insert((f, level));
        Ok(())
    }
}
