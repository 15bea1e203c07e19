//! Function-file evaluation for a ray (`func.c`): the channel values a `.cal`
//! expression sees (Dx, Nx, Px, T, Rdot, S, ...) in the primitive's function
//! space, and the primitive's real arguments.

use crate::ray::Ray;
use candela_cal::{CalLibrary, Env, Expr};
use candela_scene::Xform;
use glam::DVec3;

/// A compiled function of a modifier: its expressions and the world-to-function
/// transform given by its transform arguments (identity if none).
#[derive(Clone, Debug)]
pub struct ModFunc {
    pub exprs: Vec<Expr>,
    /// World (or instance-local) to function space.
    pub bxp: Option<Xform>,
    /// Function to world (for textures).
    pub fxp: Option<Xform>,
    pub fargs: Vec<f64>,
}

/// The environment for one evaluation.
pub struct RayEnv<'a> {
    pub ray: &'a Ray,
    /// Effective world-to-function transform.
    pub xf: Xform,
    pub args: &'a [f64],
    /// Extra channels `$28..$37`: NxP NyP NzP RdotP CrP CgP CbP for BRDF types,
    /// DxA DyA DzA for prisms; 0 otherwise.
    pub extra: [f64; 10],
}

impl<'a> RayEnv<'a> {
    /// Environment for `f` evaluated at ray `r`.
    pub fn new(f: &'a ModFunc, r: &'a Ray) -> RayEnv<'a> {
        let inst_back = r.hit.as_ref().and_then(|h| h.xf).map(|x| x.inverse());
        let xf = match (inst_back, f.bxp) {
            (Some(ib), Some(b)) => ib.then(&b),
            (Some(ib), None) => ib,
            (None, Some(b)) => b,
            (None, None) => Xform::identity(),
        };
        RayEnv { ray: r, xf, args: &f.fargs, extra: [0.0; 10] }
    }
}

fn xv(xf: &Xform, v: DVec3, n: usize) -> f64 {
    (v.x * xf.m[0][n] + v.y * xf.m[1][n] + v.z * xf.m[2][n]) / xf.sca
}

impl<'a> Env for RayEnv<'a> {
    fn channel(&self, n: usize) -> f64 {
        let r = self.ray;
        let xf = &self.xf;
        match n {
            1..=3 => xv(xf, r.dir, n - 1),
            4..=6 => xv(xf, r.ron, n - 4),
            7..=9 => {
                let j = n - 7;
                r.rop.x * xf.m[0][j] + r.rop.y * xf.m[1][j] + r.rop.z * xf.m[2][j] + xf.m[3][j]
            }
            10 => (r.dist_before + r.rot) * xf.sca,
            11 => r.rod.clamp(-1.0, 1.0),
            12 => xf.sca,
            13..=15 => xf.m[3][n - 13],
            16..=18 => xf.m[0][n - 16] / xf.sca,
            19..=21 => xf.m[1][n - 19] / xf.sca,
            22..=24 => xf.m[2][n - 22] / xf.sca,
            25 => (r.rot + r.shadow_dist_before) * xf.sca,
            26 | 27 => r.uv[n - 26],
            28..=37 => self.extra[n - 28],
            _ => 0.0,
        }
    }
    fn arg(&self, n: usize) -> f64 {
        if n == 0 { self.args.len() as f64 } else { self.args.get(n - 1).copied().unwrap_or(0.0) }
    }
    fn nargs(&self) -> usize { self.args.len() }
}

/// Evaluate expression `i` of `f` for ray `r`; `None` on a computation error.
pub fn eval(cal: &CalLibrary, f: &ModFunc, i: usize, r: &Ray) -> Option<f64> {
    let env = RayEnv::new(f, r);
    cal.eval(&f.exprs[i], &env).ok().filter(|v| v.is_finite())
}

/// Evaluate all expressions of `f` for ray `r` (one environment).
pub fn eval_all(cal: &CalLibrary, f: &ModFunc, r: &Ray, out: &mut [f64]) -> bool {
    let env = RayEnv::new(f, r);
    for (i, e) in f.exprs.iter().enumerate() {
        match cal.eval(e, &env) {
            Ok(v) if v.is_finite() => out[i] = v,
            _ => return false,
        }
    }
    true
}
