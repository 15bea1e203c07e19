//#if ORIENT
// ---------------------------------------------------------------- orientation frames (m_aniso.rs)
// The (u, v) frame of plastic2/metal2/trans2/ashik2 from their three orientation
// expressions (generated `orient_value`, pack.rs `MatBuilder::orient`).

struct Frame { u: vec3f, v: vec3f, punted: bool }

/// `perpendicular_fixed` (Radiance's `getperpendicular` without randomisation):
/// a unit vector perpendicular to unit `v`; glam's `any_orthonormal_vector` where
/// the CPU gets None.
fn perpendicular_fixed(v: vec3f) -> vec3f {
    var i = 3;
    if (v.z > -0.6 && v.z < 0.6) { i = 2; } else if (v.y > -0.6 && v.y < 0.6) { i = 1; } else if (v.x > -0.6 && v.x < 0.6) { i = 0; }
    if (i < 3) {
        var v1 = vec3f(0.0);
        v1[i] = 1.0;
        let p = cross(v1, v);
        let l = length(p);
        if (l > 0.0) { return p / l; }
    }
    let sg = select(-1.0, 1.0, v.z >= 0.0);
    let a = -1.0 / (sg + v.z);
    let bb = v.x * v.y * a;
    return vec3f(1.0 + sg * v.x * v.x * a, sg * bb, -sg * v.x);
}

/// `orient_frame`: evaluate orientation record `oi` for node `r`, map the vector
/// to world by the modifier's forward transform (words 24.. of the record) and
/// build the frame about `pnorm`; `punted` where it is undefined (then an
/// arbitrary perpendicular, as on the CPU). A failed evaluation gives u = 0,
/// i.e. a punted frame, for both the Ward types and ashik2.
fn orient_frame(oi: u32, r: Node, pnorm: vec3f) -> Frame {
    var env = ray_env(oi, r);
    let ov = orient_value(D[OFF_PAT + PATW * oi], &env);
    cal_depth(&env);
    var u = vec3f(0.0);
    if (ov.w > 0.0) {
        let b = OFF_PAT + PATW * oi + 24u;
        u = dv3(b) * ov.x + dv3(b + 3u) * ov.y + dv3(b + 6u) * ov.z;
    }
    let v = cross(pnorm, u);
    let l = length(v);
    if (l == 0.0 || !(l <= 3.0e38)) {
        let pu = perpendicular_fixed(pnorm);
        return Frame(pu, cross(pnorm, pu), true);
    }
    let vn = v / l;
    return Frame(cross(vn, pnorm), vn, false);
}
//#endif
