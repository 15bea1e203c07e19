//#if BRDF
// ---------------------------------------------------------------- plasfunc, metfunc, transfunc, *data (m_brdf.rs `m_brdf2`)
// Material record (pack/brdf.rs): flags 2 (metal | trans << 1), color 4..6, spec 7,
// trans 8, tspec 9, function record 12 (real arguments and transform of the material,
// word 0 the generated `brdf_value` case). NormDat: kind 3; specfl holds the flags.
// The function environment (`brdf_env`: the hit's channels plus NxP NyP NzP, RdotP,
// CrP CgP CbP) is set by `m_brdf2` and read by `dirbrdf` during the `direct` call
// that follows it in `rayshade_mat` (the CPU's FrozenEnv).
const M_BRDF2: u32 = 10u;

var<private> brdf_env: CalEnv;
var<private> brdf_pi: u32;
var<private> brdf_inst: u32;

/// A world vector in the function space of record `pi` over its scale (m_brdf.rs `xv`):
/// the hit instance's inverse first, then the material's transform.
fn brdf_vec(v: vec3f) -> vec3f {
    let b = OFF_PAT + PATW * brdf_pi;
    let a = mat3x3f(dv3(b + 8u), dv3(b + 11u), dv3(b + 14u));
    var w = v;
//#if INST
    if (brdf_inst != NONE) { w = xf_vec(OFF_INST + 28u * brdf_inst, v); }
//#endif
    return a * w / brdf_env.chan[11];
}

/// Direct-light coefficient (`dirbrdf`, the Func arm).
fn dirbrdf(np: NormDat, ldir: vec3f, omega: f32) -> vec3f {
    let ldot = dot(np.pnorm, ldir);
    if (ldot >= -FTINY && ldot <= FTINY) { return vec3f(0.0); }
    if (ldot < 0.0) { if (np.trans <= FTINY) { return vec3f(0.0); } } else { if (np.trans >= 1.0 - FTINY) { return vec3f(0.0); } }
    var c: vec3f;
    if (ldot > 0.0) { c = np.mcolor * (np.rdiff * (ldot * omega / PI)); } else { c = np.mcolor * (np.tdiff * (-ldot * omega / PI)); }
    if (ldot > 0.0) { if (np.rspec <= FTINY) { return c; } } else { if (np.tspec <= FTINY) { return c; } }
    let l = brdf_vec(ldir);
    var env = brdf_env;
    let v = brdf_value(D[OFF_PAT + PATW * brdf_pi], &env, l.x, l.y, l.z, omega);
    if (v.y == 0.0) { return c; }   // the CPU counts an error and keeps the diffuse part
    let d = v.x;
    if (d <= FTINY) { return c; }
    var ct = vec3f(d);
    if (ldot > 0.0) {
        if ((np.specfl & 1u) != 0u) { ct *= np.mcolor; }
        c += ct * (ldot * omega * np.rspec);
    } else {
        if ((np.specfl & 2u) != 0u) { ct *= np.mcolor; }
        c += ct * (-ldot * omega * np.tspec);
    }
    return c;
}

/// Shade plasfunc/metfunc/transfunc/plasdata/metdata/transdata (`m_brdf2`). CPU order:
/// front ambient, back ambient, direct; here the back hemisphere is pushed first so
/// the front one is popped first; `direct` runs in the caller with the returned data.
fn m_brdf2(rin: Node, mi: u32, pc: vec3f) -> NormDat {
    var r = rin;
    if ((r.crtype & SHADOW) != 0u) { return nd_none(); }
    if (r.rod < 0.0) {
        if ((P.flags & 2u) == 0u) { raytrans(r); return nd_none(); }
        r.ron = -r.ron; r.rod = -r.rod; r.pert = -r.pert;
    }
    let mf = D[OFF_MAT + 16u * mi + 2u];
    var nd: NormDat;
    nd.kind = 3u;
    nd.specfl = mf;
    nd.rspec = mp(mi, 0u);
    if ((mf & 2u) != 0u) {
        nd.trans = mp(mi, 1u) * (1.0 - nd.rspec);
        nd.tspec = nd.trans * mp(mi, 2u);
        nd.tdiff = nd.trans - nd.tspec;
    }
    nd.rdiff = 1.0 - nd.trans - nd.rspec;
    let pn = raynormal(r);
    nd.pnorm = pn.xyz;
    nd.pdot = pn.w;
    nd.mcolor = mcol(mi) * pc;
    brdf_pi = D[OFF_MAT + 16u * mi + 12u];
    brdf_inst = r.inst;
    brdf_env = ray_env(brdf_pi, r);
    let pf = brdf_vec(nd.pnorm);
    brdf_env.chan[27] = pf.x; brdf_env.chan[28] = pf.y; brdf_env.chan[29] = pf.z;
    brdf_env.chan[30] = nd.pdot;
    brdf_env.chan[31] = nd.mcolor.x; brdf_env.chan[32] = nd.mcolor.y; brdf_env.chan[33] = nd.mcolor.z;
    if (nd.trans > FTINY) { multambient(nd.mcolor * nd.trans, r, -nd.pnorm); }
    if (nd.trans < 1.0 - FTINY) { multambient(nd.mcolor * (1.0 - nd.trans), r, nd.pnorm); }
    return nd;   // direct by the caller (rayshade_mat)
}
//#endif
