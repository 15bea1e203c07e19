//! texdata (`t_data.c`) and mixdata (`mx_data.c`): normal perturbation and
//! modifier mixing driven by interpolated data files.

use crate::func::{self, ModFunc, RayEnv};
use crate::modifiers::Data;
use crate::ray::Ray;
use crate::trace::Tls;
use crate::Renderer;
use candela_cal::Expr;
use glam::DVec3;

/// texdata: perturbation = three 3-argument functions of the three data values.
#[derive(Clone, Debug)]
pub struct TexData {
    pub data: [Data; 3],
    /// Coordinate expressions (one per data dimension), transforms, arguments.
    pub f: ModFunc,
    pub funcs: [Expr; 3],
}

/// mixdata: blend `fore` and `back` by a 1-argument function of the data value.
#[derive(Clone, Debug)]
pub struct MixData {
    pub fore: u32,
    pub back: u32,
    pub data: Data,
    pub f: ModFunc,
    pub func: Expr,
}

impl Renderer {
    /// texdata (`t_data`).
    pub(crate) fn p_texdata(&self, p: &TexData, r: &mut Ray, t: &mut Tls) -> bool {
        let n = p.f.exprs.len();
        let mut pt = [0.0; 8];
        if n > 8 || !func::eval_all(&self.cal, &p.f, r, &mut pt[..n]) { t.errors += 1; return false; }
        let dv = [p.data[0].eval(&pt[..n]), p.data[1].eval(&pt[..n]), p.data[2].eval(&pt[..n])];
        let mut disp = [0.0; 3];
        {
            let env = RayEnv::new(&p.f, r);
            for (d, f) in disp.iter_mut().zip(&p.funcs) {
                match self.cal.eval_fn(f, &env, &dv) {
                    Ok(x) if x.is_finite() => *d = x,
                    _ => { t.errors += 1; return false; }
                }
            }
        }
        let mut d = DVec3::from_array(disp);
        let mut sca = 1.0;
        if let Some(fx) = &p.f.fxp {
            d = DVec3::from_array(fx.vector(d.to_array()));
            sca = fx.sca;
        }
        if let Some(xf) = r.hit.as_ref().and_then(|h| h.xf) {
            d = DVec3::from_array(xf.vector(d.to_array()));
            sca *= xf.sca;
        }
        r.pert += d / sca;
        false
    }

    /// mixdata (`mx_data`).
    pub(crate) fn p_mixdata(&self, p: &MixData, r: &mut Ray, t: &mut Tls) -> bool {
        let n = p.f.exprs.len();
        let mut pt = [0.0; 8];
        if n > 8 || !func::eval_all(&self.cal, &p.f, r, &mut pt[..n]) { t.errors += 1; return false; }
        let v = p.data.eval(&pt[..n]);
        let coef = {
            let env = RayEnv::new(&p.f, r);
            match self.cal.eval_fn(&p.func, &env, &[v]) {
                Ok(x) if x.is_finite() => x,
                _ => { t.errors += 1; return false; }
            }
        };
        self.raymixture(r, p.fore, p.back, coef, t)
    }
}
