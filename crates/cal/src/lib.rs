//! candela-cal: Radiance's function-file (`.cal`) language.
//! OWNER: cal helper. The public API below is the contract the renderer uses;
//! internals may change freely, signatures only by agreement.

use std::path::Path;

/// A compile or load error (file, line and message).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct CalError(pub String);

/// What the renderer provides while an expression is evaluated: ray channels
/// (`$1..$27`: Dx Dy Dz Nx Ny Nz Px Py Pz T Rdot S Tx Ty Tz Ix Iy Iz Jx Jy Jz Kx Ky Kz Ts Lu Lv,
/// as Radiance's `func.c` `chanvalue` numbers them) and the primitive's real arguments.
pub trait Env {
    /// Channel `n` (1-based).
    fn channel(&self, n: usize) -> f64;
    /// Real argument `n` (1-based); `arg(0)` is [`Env::nargs`].
    fn arg(&self, n: usize) -> f64;
    /// Number of real arguments.
    fn nargs(&self) -> usize;
}

/// A compiled expression, ready to evaluate (cheap to clone, `Send + Sync`).
#[derive(Clone, Debug)]
pub struct Expr {
    _id: usize,
}

/// All loaded definitions: built-ins, `rayinit.cal`, function files, `-e` definitions.
/// Built once at scene load (mutably), then shared read-only by all threads.
#[derive(Default)]
pub struct CalLibrary {}

impl CalLibrary {
    /// Built-in functions and the ray channel variables only (no rayinit.cal).
    pub fn new() -> Self { todo!() }
    /// Load a function file (once; later calls with the same file are no-ops) into
    /// the context Radiance gives it.
    pub fn load_file(&mut self, _path: &Path) -> Result<(), CalError> { todo!() }
    /// Add definitions from text (`-e` on the command line, or a whole file's text).
    pub fn define(&mut self, _src: &str, _origin: &str) -> Result<(), CalError> { todo!() }
    /// Compile an expression (a variable name like `skybr`, or any expression text)
    /// as a primitive referring to `file` (`None` or `"."` = no file) would see it.
    pub fn compile(&mut self, _expr: &str, _file: Option<&Path>) -> Result<Expr, CalError> { todo!() }
    /// Evaluate. Errors (division by zero, bad power, undefined names at run time)
    /// come back as `Err` so the caller can warn and skip the pattern.
    pub fn eval(&self, _e: &Expr, _env: &dyn Env) -> Result<f64, CalError> { todo!() }
}
