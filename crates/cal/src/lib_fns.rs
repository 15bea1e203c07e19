//! Built-in library functions (calfunc.c, rt/func.c, rt/noise3.c, rcalc's `in`).

/// Which built-ins are present.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LibSet {
    /// rtrace/rpict: standard + arg, erf, erfc, source_*, noise.
    Rt,
    /// rcalc: standard + `in`.
    Rcalc,
}

/// How math errors are detected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MathMode {
    /// As the Radiance sources intend (`isnan` available): a NaN or infinite
    /// result of a library function or `^` is an error (value 0).
    Checked,
    /// As the installed Radiance 6.0a binaries behave: NaN and infinite
    /// results pass through silently; only division by zero and bad
    /// `select` indices are errors.
    Lenient,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum LibFn {
    If,
    Select,
    Min,
    Max,
    Rand,
    Floor,
    Ceil,
    Sqrt,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Atan2,
    Exp,
    Log,
    Log10,
    Arg,
    Erf,
    Erfc,
    SourceCorr,
    SourceTheta,
    SourcePhi,
    Noise3,
    Noise3x,
    Noise3y,
    Noise3z,
    Fnoise3,
    In,
}

pub(crate) fn lookup(set: LibSet, name: &str) -> Option<LibFn> {
    use LibFn::*;
    let f = match name {
        "if" => If,
        "select" => Select,
        "min" => Min,
        "max" => Max,
        "rand" => Rand,
        "floor" => Floor,
        "ceil" => Ceil,
        "sqrt" => Sqrt,
        "sin" => Sin,
        "cos" => Cos,
        "tan" => Tan,
        "asin" => Asin,
        "acos" => Acos,
        "atan" => Atan,
        "atan2" => Atan2,
        "exp" => Exp,
        "log" => Log,
        "log10" => Log10,
        _ => {
            return match set {
                LibSet::Rt => match name {
                    "arg" => Some(Arg),
                    "erf" => Some(Erf),
                    "erfc" => Some(Erfc),
                    "source_corr" => Some(SourceCorr),
                    "source_theta" => Some(SourceTheta),
                    "source_phi" => Some(SourcePhi),
                    "noise3" => Some(Noise3),
                    "noise3x" => Some(Noise3x),
                    "noise3y" => Some(Noise3y),
                    "noise3z" => Some(Noise3z),
                    "fnoise3" => Some(Fnoise3),
                    _ => None,
                },
                LibSet::Rcalc => match name {
                    "in" => Some(In),
                    _ => None,
                },
            }
        }
    };
    Some(f)
}

impl LibFn {
    /// Declared with `:` (pure, may be folded).
    pub(crate) fn is_const(self) -> bool {
        !matches!(self, LibFn::Arg | LibFn::SourceCorr | LibFn::SourceTheta | LibFn::SourcePhi | LibFn::In)
    }
    pub(crate) fn name(self) -> &'static str {
        use LibFn::*;
        match self {
            If => "if",
            Select => "select",
            Min => "min",
            Max => "max",
            Rand => "rand",
            Floor => "floor",
            Ceil => "ceil",
            Sqrt => "sqrt",
            Sin => "sin",
            Cos => "cos",
            Tan => "tan",
            Asin => "asin",
            Acos => "acos",
            Atan => "atan",
            Atan2 => "atan2",
            Exp => "exp",
            Log => "log",
            Log10 => "log10",
            Arg => "arg",
            Erf => "erf",
            Erfc => "erfc",
            SourceCorr => "source_corr",
            SourceTheta => "source_theta",
            SourcePhi => "source_phi",
            Noise3 => "noise3",
            Noise3x => "noise3x",
            Noise3y => "noise3y",
            Noise3z => "noise3z",
            Fnoise3 => "fnoise3",
            In => "in",
        }
    }
    /// One-argument pure math function.
    pub(crate) fn unary(self) -> Option<fn(f64) -> f64> {
        use LibFn::*;
        Some(match self {
            Rand => rand,
            Floor => f64::floor,
            Ceil => f64::ceil,
            Sqrt => f64::sqrt,
            Sin => f64::sin,
            Cos => f64::cos,
            Tan => f64::tan,
            Asin => f64::asin,
            Acos => f64::acos,
            Atan => f64::atan,
            Exp => f64::exp,
            Log => f64::ln,
            Log10 => f64::log10,
            Erf => erf,
            Erfc => erfc,
            _ => return None,
        })
    }
}

/// Radiance's `rand(x)` (its literal constants, which are not exactly `E` and `PI/4`, on purpose).
#[allow(clippy::approx_constant)]
pub(crate) fn rand(x: f64) -> f64 {
    let mut x = x;
    x *= 1.0 / (1.0 + x * x) + 2.71828182845904;
    x += 0.785398163397447 - x.floor();
    x = 1e5 / x;
    x - x.floor()
}

extern "C" {
    #[link_name = "erf"]
    fn c_erf(x: f64) -> f64;
    #[link_name = "erfc"]
    fn c_erfc(x: f64) -> f64;
}

/// C library `erf`.
pub(crate) fn erf(x: f64) -> f64 {
    // SAFETY: pure libm function taking and returning a double.
    unsafe { c_erf(x) }
}
/// C library `erfc`.
pub(crate) fn erfc(x: f64) -> f64 {
    // SAFETY: pure libm function taking and returning a double.
    unsafe { c_erfc(x) }
}

#[derive(Debug)]
pub(crate) enum ConstErr {
    TooFew,
    Math,
}

/// Evaluate a pure library function with constant arguments (parse-time reduction).
pub(crate) fn eval_const(f: LibFn, a: &[f64], mode: MathMode) -> Result<f64, ConstErr> {
    use LibFn::*;
    let need = |n: usize| if a.len() < n { Err(ConstErr::TooFew) } else { Ok(()) };
    let v = match f {
        If => {
            need(1)?;
            if a[0] > 0.0 {
                need(2)?;
                a[1]
            } else {
                need(3)?;
                a[2]
            }
        }
        Select => {
            need(1)?;
            let n = c_int(a[0] + 0.5) as i64;
            if a[0] < -0.5 || a[0].is_nan() || n >= a.len() as i64 || n < 0 {
                return Err(ConstErr::Math);
            }
            if n == 0 {
                (a.len() - 1) as f64
            } else {
                a[n as usize]
            }
        }
        Min | Max => {
            need(1)?;
            let mut m = a[0];
            for &v in a[1..].iter().rev() {
                m = minmax_step(f == Max, m, v);
            }
            m
        }
        Atan2 => {
            need(2)?;
            a[0].atan2(a[1])
        }
        Noise3 | Noise3x | Noise3y | Noise3z | Fnoise3 => {
            need(3)?;
            noise_value(f, a[0], a[1], a[2])
        }
        _ => match f.unary() {
            Some(u) => {
                need(1)?;
                u(a[0])
            }
            None => return Err(ConstErr::Math),
        },
    };
    if mode == MathMode::Checked && !v.is_finite() {
        return Err(ConstErr::Math);
    }
    Ok(v)
}

pub(crate) fn noise_value(f: LibFn, x: f64, y: f64, z: f64) -> f64 {
    use crate::noise;
    match f {
        LibFn::Noise3 => noise::noise3(x, y, z, 3),
        LibFn::Noise3x => noise::noise3(x, y, z, 0),
        LibFn::Noise3y => noise::noise3(x, y, z, 1),
        LibFn::Noise3z => noise::noise3(x, y, z, 2),
        _ => noise::fnoise3(x, y, z),
    }
}

/// One step of `max`/`min` as the Radiance 6.0a binaries compute it
/// (SSE max/min: a NaN on either side yields the new argument).
#[inline]
pub(crate) fn minmax_step(is_max: bool, m: f64, v: f64) -> f64 {
    if is_max {
        if m > v {
            m
        } else {
            v
        }
    } else if m < v {
        m
    } else {
        v
    }
}

/// C `(int)x` as x86-64 computes it (out of range and NaN give `INT_MIN`).
#[inline]
pub(crate) fn c_int(x: f64) -> i32 {
    if x.is_nan() || x >= 2147483648.0 || x <= -2147483649.0 {
        i32::MIN
    } else {
        x as i32
    }
}
