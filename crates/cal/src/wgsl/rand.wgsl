// ---- rand(x): Radiance's hash, in double-f32 arithmetic ----

fn cal_df_qs(a: f32, b: f32) -> vec2<f32> {
    let s = a + b;
    return vec2<f32>(s, b - (s - a));
}
fn cal_df_ts(a: f32, b: f32) -> vec2<f32> {
    let s = a + b;
    let bb = s - a;
    return vec2<f32>(s, (a - (s - bb)) + (b - bb));
}
fn cal_df_add(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let s = cal_df_ts(a.x, b.x);
    let t = cal_df_ts(a.y, b.y);
    let u = cal_df_qs(s.x, s.y + t.x);
    return cal_df_qs(u.x, u.y + t.y);
}
fn cal_df_mul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let p = a.x * b.x;
    let e = fma(a.x, b.x, -p) + (a.x * b.y + a.y * b.x);
    return cal_df_qs(p, e);
}
fn cal_df_div(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let q1 = a.x / b.x;
    var r = cal_df_add(a, -cal_df_mul(b, vec2<f32>(q1, 0.0)));
    let q2 = r.x / b.x;
    r = cal_df_add(r, -cal_df_mul(b, vec2<f32>(q2, 0.0)));
    let q3 = r.x / b.x;
    return cal_df_add(cal_df_qs(q1, q2), vec2<f32>(q3, 0.0));
}
fn cal_df_floor(a: vec2<f32>) -> vec2<f32> {
    let f = floor(a.x);
    if (f != a.x) { return vec2<f32>(f, 0.0); }
    return cal_df_qs(f, floor(a.y));
}
fn cal_df_frac(a: vec2<f32>) -> vec2<f32> {
    return cal_df_add(a, -cal_df_floor(a));
}

/// Radiance's rand(x) (calfunc.c l_rand), evaluated with ~48-bit precision.
fn cal_m_rand(x0: f32) -> f32 {
    let x = vec2<f32>(x0, 0.0);
    let one = vec2<f32>(1.0, 0.0);
    let d = cal_df_add(one, cal_df_mul(x, x));
    // 2.71828182845904 as a double-f32
    let e = vec2<f32>(2.7182817459106445, 8.254839656274271e-8);
    var y = cal_df_mul(x, cal_df_add(cal_df_div(one, d), e));
    // 0.785398163397447 as a double-f32
    let q = vec2<f32>(0.7853981852531433, -2.1855695919725804e-8);
    y = cal_df_add(cal_df_frac(y), q);
    y = cal_df_div(vec2<f32>(100000.0, 0.0), y);
    let r = cal_df_frac(y);
    return r.x + r.y;
}
fn cal_rand(env: ptr<function, CalEnv>, x: f32) -> f32 { return cal_end(env, cal_m_rand(x)); }
