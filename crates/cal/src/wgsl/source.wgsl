// ---- source_corr / source_theta / source_phi (rt/func.c) ----

fn cal_source_adj(env: ptr<function, CalEnv>, a: f32) -> f32 {
    if ((*env).nargs > 1u) { return a * (*env).arg[0]; }
    return a;
}
fn cal_source_corr(env: ptr<function, CalEnv>, adj: f32, kind: i32) -> f32 {
    let nr = (*env).nargs;
    let dx = (*env).chan[0];
    let dy = (*env).chan[1];
    let dz = (*env).chan[2];
    switch kind {
        case 0: { return adj; }
        case 1: { return adj / (*env).chan[10]; }
        case 2: {
            if (nr < 4u) { return cal_fatal(env); }
            let a2 = (*env).arg[1];
            let a3 = (*env).arg[2];
            let a4 = (*env).arg[3];
            return adj / (abs(dx) * a3 * a4 + abs(dy) * a2 * a4 + abs(dz) * a2 * a3);
        }
        case 3: {
            if (nr < 4u) { return cal_fatal(env); }
            let a2 = (*env).arg[1];
            let a3 = (*env).arg[2];
            let a4 = (*env).arg[3];
            let ts = (*env).chan[24];
            var d = abs((*env).chan[6] - dx * ts) - a2 * 0.5;
            var den = select(0.0, d * a3 * a4, d > 0.0);
            d = abs((*env).chan[7] - dy * ts) - a3 * 0.5;
            den = den + select(0.0, d * a2 * a4, d > 0.0);
            d = abs((*env).chan[8] - dz * ts) - a4 * 0.5;
            den = den + select(0.0, d * a2 * a3, d > 0.0);
            return adj * ts / den;
        }
        case 4: {
            if (nr < 3u) { return cal_fatal(env); }
            let a2 = (*env).arg[1];
            let a3 = (*env).arg[2];
            var s = sqrt((1.0 - dz) * (1.0 + dz));
            var d = dz;
            if (dz >= 1.0) { s = 4.4721358e-4; d = 1.0; }
            return adj / (a2 * a3 * s + 0.785398163397448 * a2 * a2 * abs(d));
        }
        default: { return cal_fatal(env); }
    }
}
fn cal_source_theta(env: ptr<function, CalEnv>) -> f32 {
    let dz = (*env).chan[2];
    if (dz >= 1.0) { return 0.0; }
    if (dz <= -1.0) { return 180.0; }
    return 57.2957795130823209 * cal_m_acos(dz);
}
fn cal_source_phi(env: ptr<function, CalEnv>, a: f32) -> f32 {
    var angle = 57.2957795130823209 * cal_m_atan2(-(*env).chan[1], -(*env).chan[0]);
    if (angle < 0.0) { angle = angle + 360.0; }
    switch cal_cint_half(a) {
        case 90: {
            if (angle >= 180.0) { angle = angle - 180.0; }
            if (angle < 90.0) { return angle; }
            return 180.0 - angle;
        }
        case 180: {
            if (angle < 180.0) { return angle; }
            return 360.0 - angle;
        }
        case 360: { return angle; }
        default: { return cal_fatal(env); }
    }
}
