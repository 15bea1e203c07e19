//#if ASHIK
// ---------------------------------------------------------------- ashik2 (m_ashik.rs)
// Ashikhmin-Shirley anisotropic Phong with Schlick's Fresnel term. Material record:
// color 4..6, scolor 7..9, upow 10, vpow 11, orientation record 12 (pack.rs).
// NormDat: kind 1, mcolor, scolor, u, v, ua = up, va = vp, pnorm, pdot, rdir;
// specfl bit SP_REFL / SP_RBLT as SPA_REFL / SPA_RBLT.

fn schlick(d: f32) -> f32 { let p = 1.0 - d; return p * p * p * p * p; }

/// ln(1 - s) for 0 <= s < 1, without cancellation for small s (f32).
fn log1m(s: f32) -> f32 {
    if (s < 1e-3) { return -s * (1.0 + s * (0.5 + s * (1.0 / 3.0))); }
    return log(1.0 - s);
}

/// Direct-light coefficient (`dirashik`).
fn dirashik(np: NormDat, ldir: vec3f, omega: f32) -> vec3f {
    let ldot = dot(np.pnorm, ldir);
    if (ldot <= FTINY) { return vec3f(0.0); }
    var c = np.mcolor * (ldot * omega * (1.0 / PI) * (1.0 - schlick(ldot)));
    if ((np.specfl & SP_REFL) == 0u) { return c; }
    var h = ldir - np.rdir;
    let l = length(h);
    if (l > 0.0) { h = h / l; }
    let uh = dot(np.u, h);
    let vh = dot(np.v, h);
    let dn = dot(np.pnorm, h);
    // pow(dn, (d1 + d2) / (1 - dn²)) with 1 - dn² = (u·h)² + (v·h)² (orthonormal frame,
    // unit h): the same quantity without f32 cancellation near the highlight
    let s = uh * uh + vh * vh;
    var d = 0.0;
    if (dn > 0.0) {
        if (s > 0.0) {
            let e = (uh * uh * np.ua + vh * vh * np.va) / s;
            d = exp(e * 0.5 * log1m(min(s, 1.0)));
        } else {
            d = 1.0;
        }
    }
    d *= sqrt((np.ua + 1.0) * (np.va + 1.0));
    d /= 8.0 * PI * dot(ldir, h) * max(ldot, np.pdot);
    if (d > FTINY) { c += np.scolor * (d * ldot * omega); }
    return c;
}

/// Shade ashik2 (`m_ashik`). CPU order: ashiksamp (traced at once), multambient,
/// direct; here the hemisphere is queued and the specular sample drawn and pushed
/// on top of it; `direct` runs in the caller with the returned data.
fn m_ashik(rin: Node, mi: u32, pc: vec3f, fr: Frame) -> NormDat {
    var r = rin;
    if (r.rod < 0.0) {
        if ((P.flags & 2u) == 0u) { raytrans(r); return nd_none(); }
        r.ron = -r.ron; r.rod = -r.rod;
    }
    var nd: NormDat;
    nd.kind = 1u;
    nd.pnorm = r.ron;
    nd.pdot = max(r.rod, 0.001);
    nd.mcolor = mcol(mi) * pc;
    nd.scolor = vec3f(mp(mi, 0u), mp(mi, 1u), mp(mi, 2u));
    nd.ua = mp(mi, 3u);
    nd.va = mp(mi, 4u);
    nd.rdir = r.dir;
    nd.prdir = r.dir;
    if (intens(nd.scolor) > FTINY) {
        nd.specfl |= SP_REFL;
        if (P.st >= bright(nd.scolor) - FTINY) { nd.specfl |= SP_RBLT; }
        let fres = schlick(nd.pdot);
        nd.scolor += (vec3f(1.0) - nd.scolor) * fres;
    }
    // fr: orient_frame, computed by rayshade_mat
    nd.u = fr.u; nd.v = fr.v;
    if (fr.punted) {
        let p = 2.0 / (1.0 / (nd.ua + 1e-5) + 1.0 / (nd.va + 1e-5));
        nd.ua = p; nd.va = p;
    }
    if (intens(nd.mcolor) > FTINY) {
        var a = nd.mcolor;
        if ((nd.specfl & SP_RBLT) != 0u) { a += nd.scolor; }
        multambient(a, r, nd.pnorm);
    }
    if ((nd.specfl & (SP_REFL | SP_RBLT)) == SP_REFL) { ashiksamp(r, nd); }
    return nd;   // direct by the caller (rayshade_mat)
}

/// The specular sample (`ashiksamp`, one sample at -ss <= 1.5).
fn ashiksamp(r: Node, np: NormDat) {
    var c = rayorigin(r, RSPECULAR, np.scolor, true);
    if (c.weight <= 0.0 || !roulette(&c)) { return; }
    for (var tr = 0; tr < 10; tr++) {
        work++;
        let phi = 2.0 * PI * rand();
        let rv1 = rand();
        var cosph = sqrt(np.va + 1.0) * cos(phi);
        var sinph = sqrt(np.ua + 1.0) * sin(phi);
        let d = 1.0 / sqrt(cosph * cosph + sinph * sinph);
        cosph *= d; sinph *= d;
        let costh = pow(rv1, 1.0 / (np.ua * cosph * cosph + np.va * sinph * sinph + 1.0));
        if (!(costh > FTINY)) { continue; }   // (also pow(0, x) where the driver gives NaN)
        let sinth = sqrt(1.0 - costh * costh);
        let h = np.u * (cosph * sinth) + np.v * (sinph * sinth) + np.pnorm * costh;
        let dir = r.dir + h * (-2.0 * dot(h, r.dir));
        if (dot(dir, r.ron) <= FTINY) { continue; }
        c.dir = normalize(dir);
        push(c);
        return;
    }
}
//#endif
