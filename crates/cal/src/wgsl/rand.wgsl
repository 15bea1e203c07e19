// ---- rand(x): Radiance's hash, in double-f32 arithmetic ----
//
// Error-free transformations (two-sum, Dekker products) break when a driver
// re-associates inexact float operations (Mesa's NIR does). Every rounding step
// goes through cal_o(), an identity the optimiser cannot see through: `z` is 0
// at run time but comes from the env (nargs >> 31), so it is not a constant.

fn cal_o(x: f32, z: u32) -> f32 { return bitcast<f32>(bitcast<u32>(x) ^ z); }
fn cal_df_qs(a: f32, b: f32, z: u32) -> vec2<f32> {
    let s = cal_o(a + b, z);
    return vec2<f32>(s, cal_o(b - cal_o(s - a, z), z));
}
fn cal_df_ts(a: f32, b: f32, z: u32) -> vec2<f32> {
    let s = cal_o(a + b, z);
    let bb = cal_o(s - a, z);
    let e = cal_o(a - cal_o(s - bb, z), z) + cal_o(b - bb, z);
    return vec2<f32>(s, cal_o(e, z));
}
fn cal_df_add(a: vec2<f32>, b: vec2<f32>, z: u32) -> vec2<f32> {
    let s = cal_df_ts(a.x, b.x, z);
    let t = cal_df_ts(a.y, b.y, z);
    let u = cal_df_qs(s.x, cal_o(s.y + t.x, z), z);
    return cal_df_qs(u.x, cal_o(u.y + t.y, z), z);
}
fn cal_df_split(a: f32, z: u32) -> vec2<f32> {
    let c = cal_o(4097.0 * a, z);
    let h = cal_o(c - cal_o(c - a, z), z);
    return vec2<f32>(h, cal_o(a - h, z));
}
fn cal_df_mul(a: vec2<f32>, b: vec2<f32>, z: u32) -> vec2<f32> {
    let p = cal_o(a.x * b.x, z);
    let sa = cal_df_split(a.x, z);
    let sb = cal_df_split(b.x, z);
    var e = cal_o(cal_o(sa.x * sb.x, z) - p, z);
    e = cal_o(e + cal_o(sa.x * sb.y, z), z);
    e = cal_o(e + cal_o(sa.y * sb.x, z), z);
    e = cal_o(e + cal_o(sa.y * sb.y, z), z);
    e = cal_o(e + cal_o(cal_o(a.x * b.y, z) + cal_o(a.y * b.x, z), z), z);
    return cal_df_qs(p, e, z);
}
fn cal_df_neg(a: vec2<f32>) -> vec2<f32> { return vec2<f32>(-a.x, -a.y); }
fn cal_df_div(a: vec2<f32>, b: vec2<f32>, z: u32) -> vec2<f32> {
    let q1 = cal_o(a.x / b.x, z);
    var r = cal_df_add(a, cal_df_neg(cal_df_mul(b, vec2<f32>(q1, 0.0), z)), z);
    let q2 = cal_o(r.x / b.x, z);
    r = cal_df_add(r, cal_df_neg(cal_df_mul(b, vec2<f32>(q2, 0.0), z)), z);
    let q3 = cal_o(r.x / b.x, z);
    return cal_df_add(cal_df_qs(q1, q2, z), vec2<f32>(q3, 0.0), z);
}
fn cal_df_floor(a: vec2<f32>, z: u32) -> vec2<f32> {
    let f = floor(a.x);
    if (f != a.x) { return vec2<f32>(f, 0.0); }
    return cal_df_qs(f, floor(a.y), z);
}
fn cal_df_frac(a: vec2<f32>, z: u32) -> vec2<f32> {
    return cal_df_add(a, cal_df_neg(cal_df_floor(a, z)), z);
}

/// Radiance's rand(x) (calfunc.c l_rand), evaluated with ~48-bit precision.
fn cal_m_rand(x0: f32, z: u32) -> f32 {
    let x = vec2<f32>(x0, 0.0);
    let one = vec2<f32>(1.0, 0.0);
    let d = cal_df_add(one, cal_df_mul(x, x, z), z);
    // 2.71828182845904 as a double-f32
    let e = vec2<f32>(2.7182817459106445, 8.254839656274271e-8);
    var y = cal_df_mul(x, cal_df_add(cal_df_div(one, d, z), e, z), z);
    // 0.785398163397447 as a double-f32
    let q = vec2<f32>(0.7853981852531433, -2.1855695919725804e-8);
    y = cal_df_add(cal_df_frac(y, z), q, z);
    y = cal_df_div(vec2<f32>(100000.0, 0.0), y, z);
    let r = cal_df_frac(y, z);
    return r.x + r.y;
}
fn cal_rand(env: ptr<function, CalEnv>, x: f32) -> f32 { return cal_end(env, cal_m_rand(x, (*env).nargs >> 31u)); }
