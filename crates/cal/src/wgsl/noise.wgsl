// ---- noise3 / noise3x,y,z / fnoise3 (rt/noise3.c, as crates/cal/src/noise.rs) ----

/// Perlin's permutation, four entries per word.
var<private> cal_perm: array<u32, 64> = array<u32, 64>(
    0x5b89a097u, 0x0d830f5au, 0x35605fc9u, 0xe107e9c2u, 0x1e67248cu, 0x63088e45u, 0x0a15f025u, 0x9406be17u,
    0x4bea78f7u, 0x3ec51a00u, 0xcbdbfc5eu, 0x200b2375u, 0x5821b139u, 0x573895edu, 0x887d14aeu, 0xaf44a8abu,
    0x8647a54au, 0xa61b308bu, 0xe79e924du, 0x7ae56f53u, 0xe685d33cu, 0x295c69dcu, 0x28f52e37u, 0x368f66f4u,
    0xa13f1941u, 0x4950d801u, 0xbb844cd1u, 0xa91259d0u, 0x8287c4c8u, 0x569fbc74u, 0xc66d64a4u, 0x4003baadu,
    0xfae2d934u, 0xca057b7cu, 0x7e769326u, 0xd45552ffu, 0xe33bcecfu, 0x113a102fu, 0x2a1cbdb6u, 0xd5aab7dfu,
    0x0298f877u, 0x46a39a2cu, 0x9b6599ddu, 0x09ac2ba7u, 0xfd271681u, 0x6e6c6213u, 0xe8e0714fu, 0x6870b9b2u,
    0xe461f6dau, 0xc1f222fbu, 0x0c90d2eeu, 0xf1a2b3bfu, 0xeb913351u, 0x6bef0ef9u, 0x1fd6c031u, 0x9d6ac7b5u,
    0xb0cc54b8u, 0x2d327973u, 0xfe96047fu, 0x5dcdec8au, 0x1d4372deu, 0x8df34818u, 0x424ec380u, 0xb49c3dd7u);

fn cal_p(i: i32) -> i32 {
    let k = u32(i) & 255u;
    return i32((cal_perm[k >> 2u] >> ((k & 3u) * 8u)) & 255u);
}
fn cal_grad(hash: i32, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15;
    let u = select(y, x, h < 8);
    let v = select(select(z, x, h == 12 || h == 14), y, h < 4);
    return select(-u, u, (h & 1) == 0) + select(-v, v, (h & 2) == 0);
}
fn cal_fade(t: f32) -> f32 { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }
/// fade(t) - fade(t - d), exactly integrated (3-point Gauss-Legendre on 30 x^2 (1-x)^2).
fn cal_dfade(t: f32, d: f32) -> f32 {
    let m = t - 0.5 * d;
    let h = 0.5 * d * 0.774596669241483;
    let a = m - h;
    let b = m + h;
    let fa = a * a * (1.0 - a) * (1.0 - a);
    let fm = m * m * (1.0 - m) * (1.0 - m);
    let fb = b * b * (1.0 - b) * (1.0 - b);
    return d * 15.0 * (0.555555555555556 * (fa + fb) + 0.888888888888889 * fm);
}
fn cal_cell(x: f32) -> i32 { return i32(x) - select(0, 1, x < 0.0); }
fn cal_hash(xi: i32, yi: i32, zi: i32, c: i32) -> i32 {
    return cal_p(cal_p(cal_p(xi + (c & 1)) + yi + ((c >> 1u) & 1)) + zi + ((c >> 2u) & 1));
}

fn cal_perlin(x: f32, y: f32, z: f32) -> f32 {
    let xi = cal_cell(x);
    let yi = cal_cell(y);
    let zi = cal_cell(z);
    let fx = x - f32(xi);
    let fy = y - f32(yi);
    let fz = z - f32(zi);
    let u = cal_fade(fx);
    let v = cal_fade(fy);
    let w = cal_fade(fz);
    let X = xi & 255;
    let Y = yi & 255;
    let Z = zi & 255;
    let a = cal_p(X) + Y;
    let aa = cal_p(a) + Z;
    let ab = cal_p(a + 1) + Z;
    let b = cal_p(X + 1) + Y;
    let ba = cal_p(b) + Z;
    let bb = cal_p(b + 1) + Z;
    return mix(
        mix(mix(cal_grad(cal_p(aa), fx, fy, fz), cal_grad(cal_p(ba), fx - 1.0, fy, fz), u),
            mix(cal_grad(cal_p(ab), fx, fy - 1.0, fz), cal_grad(cal_p(bb), fx - 1.0, fy - 1.0, fz), u), v),
        mix(mix(cal_grad(cal_p(aa + 1), fx, fy, fz - 1.0), cal_grad(cal_p(ba + 1), fx - 1.0, fy, fz - 1.0), u),
            mix(cal_grad(cal_p(ab + 1), fx, fy - 1.0, fz - 1.0), cal_grad(cal_p(bb + 1), fx - 1.0, fy - 1.0, fz - 1.0), u), v),
        w);
}

/// N(f) - N(f - d e_axis) inside cell (xi, yi, zi), f = fractional coordinates.
fn cal_perlin_diff(xi: i32, yi: i32, zi: i32, f: vec3<f32>, axis: i32, d: f32) -> f32 {
    let X = xi & 255;
    let Y = yi & 255;
    let Z = zi & 255;
    let u = vec3<f32>(cal_fade(f.x), cal_fade(f.y), cal_fade(f.z));
    let du = cal_dfade(f[axis], d);
    var e = vec3<f32>(0.0, 0.0, 0.0);
    e[axis] = 1.0;
    let fs = f - d * e;
    var sum = 0.0;
    for (var c = 0; c < 8; c++) {
        let cc = vec3<f32>(f32(c & 1), f32((c >> 1u) & 1), f32((c >> 2u) & 1));
        let h = cal_hash(X, Y, Z, c);
        let g1 = cal_grad(h, fs.x - cc.x, fs.y - cc.y, fs.z - cc.z);
        let ga = cal_grad(h, e.x, e.y, e.z);
        var r = 1.0;
        var wi = 0.0;
        var dw = 0.0;
        for (var k = 0; k < 3; k++) {
            let wk = select(1.0 - u[k], u[k], cc[k] > 0.5);
            if (k == axis) {
                wi = wk;
                dw = select(-du, du, cc[k] > 0.5);
            } else {
                r = r * wk;
            }
        }
        sum = sum + r * (wi * d * ga + dw * g1);
    }
    return sum;
}

/// noise3x/y/z: (N(p) - N(p - 0.0005 e_axis)) / 0.0005 without cancellation.
fn cal_noise3d(x: f32, y: f32, z: f32, axis: i32) -> f32 {
    let p = vec3<f32>(x, y, z);
    let ci = vec3<i32>(cal_cell(x), cal_cell(y), cal_cell(z));
    let f = p - vec3<f32>(ci);
    let eps = 0.0005;
    let fa = f[axis];
    var d = 0.0;
    if (fa >= eps) {
        d = cal_perlin_diff(ci.x, ci.y, ci.z, f, axis, eps);
    } else {
        d = cal_perlin_diff(ci.x, ci.y, ci.z, f, axis, fa);
        var c0 = ci;
        c0[axis] = c0[axis] - 1;
        var f0 = f;
        f0[axis] = 1.0;
        d = d + cal_perlin_diff(c0.x, c0.y, c0.z, f0, axis, eps - fa);
    }
    return d / eps;
}

fn cal_frand(s0: i32) -> f32 {
    let s1 = u32(s0);
    let s = (s1 << 13u) ^ s1;
    let t = (s * (s * s * 15731u + 789221u) + 1376312589u) & 0x7fffffffu;
    return 1.0 - f32(t) / 1073741824.0;
}
fn cal_frand3(x: i32, y: i32, z: i32) -> f32 {
    return cal_frand(i32(17u * u32(x) + 23u * u32(y) + 29u * u32(z)));
}
/// floor(2000 a) for 0 <= a < 1, exactly.
fn cal_fl2000(a: f32) -> i32 {
    let h = bitcast<f32>(bitcast<u32>(a) & 0xffffff00u);
    let l = a - h;
    let A = 2000.0 * h;
    let B = 2000.0 * l;
    let ia = floor(A);
    let ra = A - ia;
    var k = i32(ia);
    if (-B > ra) { k = k - 1; } else if (B >= 1.0 - ra) { k = k + 1; }
    return k;
}
/// (long)(2000 * x), exactly (|x| < ~1e6).
fn cal_t2000(x: f32) -> i32 {
    let ax = abs(x);
    let ti = trunc(ax);
    let r = 2000 * i32(ti) + cal_fl2000(ax - ti);
    return select(r, -r, x < 0.0);
}

fn cal_fnoise3(x0: f32, y0: f32, z0: f32) -> f32 {
    let xs = vec3<f32>(x0, y0, z0);
    var t: array<i32, 3>;
    var v: array<i32, 3>;
    var beg: array<i32, 3>;
    var fval: array<f32, 8>;
    var s: i32 = 2000;
    for (var i = 0; i < 3; i++) {
        t[i] = cal_t2000(xs[i]);
        beg[i] = s * i32(floor(xs[i]));
    }
    for (var j = 0; j < 8; j++) {
        for (var i = 0; i < 3; i++) {
            v[i] = beg[i];
            if ((j & (1 << u32(i))) != 0) { v[i] = v[i] + s; }
        }
        fval[j] = cal_frand3(v[0], v[1], v[2]);
    }
    loop {
        var fc = 0.0;
        for (var j = 0; j < 8; j++) { fc = fc + fval[j]; }
        fc = fc * 0.125;
        s = s >> 1u;
        if (s == 0) { return fc; }
        let se = f32(s) * 0.0005;
        var branch = 0;
        for (var i = 0; i < 3; i++) {
            v[i] = beg[i] + s;
            if (t[i] > v[i]) { branch = branch | (1 << u32(i)); }
        }
        fc = fc + se * cal_frand3(v[0], v[1], v[2]);
        fval[~branch & 7] = fc;
        for (var i = 0; i < 3; i++) {
            let bi = 1 << u32(i);
            if ((branch & bi) != 0) { v[i] = v[i] + s; } else { v[i] = v[i] - s; }
            var f2 = 0.0;
            for (var j = 0; j < 8; j++) {
                if (((~(j ^ branch)) & bi) != 0) { f2 = f2 + fval[j]; }
            }
            f2 = 0.25 * f2 + se * cal_frand3(v[0], v[1], v[2]);
            fval[~(branch ^ bi) & 7] = f2;
            v[i] = beg[i] + s;
        }
        for (var i = 0; i < 3; i++) {
            let bi = 1 << u32(i);
            var j = i + 1;
            if (j == 3) { j = 0; }
            if ((branch & (1 << u32(j))) != 0) { v[j] = v[j] + s; } else { v[j] = v[j] - s; }
            j = j + 1;
            if (j == 3) { j = 0; }
            if ((branch & (1 << u32(j))) != 0) { v[j] = v[j] + s; } else { v[j] = v[j] - s; }
            var f3 = fval[branch & ~bi] + fval[branch | bi];
            f3 = 0.5 * f3 + se * cal_frand3(v[0], v[1], v[2]);
            fval[branch ^ bi] = f3;
            j = i + 1;
            if (j == 3) { j = 0; }
            v[j] = beg[j] + s;
            j = j + 1;
            if (j == 3) { j = 0; }
            v[j] = beg[j] + s;
        }
        for (var i = 0; i < 3; i++) {
            if ((branch & (1 << u32(i))) != 0) { beg[i] = beg[i] + s; }
        }
    }
    return 0.0;
}
