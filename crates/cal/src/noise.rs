//! Radiance's noise functions (`src/rt/noise3.c`): Perlin's improved noise
//! with finite-difference gradients, and the fractal `fnoise3`. Integer
//! arithmetic follows the C code (64-bit `long`, wrapping), so values match.

const EPSILON: f64 = 0.0005;

fn frand(s: i64) -> f64 {
    let s = (s << 13) ^ s;
    let t = s
        .wrapping_mul(s.wrapping_mul(s).wrapping_mul(15731).wrapping_add(789221))
        .wrapping_add(1376312589)
        & 0x7fff_ffff;
    1.0 - t as f64 / 1073741824.0
}

fn frand3(x: i64, y: i64, z: i64) -> f64 {
    frand(17i64.wrapping_mul(x).wrapping_add(23i64.wrapping_mul(y)).wrapping_add(29i64.wrapping_mul(z)))
}

/// `fnoise3(x,y,z)`: fractal noise in about -1..1.
pub fn fnoise3(x0: f64, y0: f64, z0: f64) -> f64 {
    let x = [x0, y0, z0];
    let mut t = [0i64; 3];
    let mut v = [0i64; 3];
    let mut beg = [0i64; 3];
    let mut fval = [0f64; 8];
    let mut s: i64 = (1.0 / EPSILON) as i64;
    for i in 0..3 {
        t[i] = (s as f64 * x[i]) as i64;
        beg[i] = (s as f64 * x[i].floor()) as i64;
    }
    for (j, fv) in fval.iter_mut().enumerate() {
        for i in 0..3 {
            v[i] = beg[i];
            if j & (1 << i) != 0 {
                v[i] = v[i].wrapping_add(s);
            }
        }
        *fv = frand3(v[0], v[1], v[2]);
    }
    loop {
        let mut fc = 0.0f64;
        for fv in &fval {
            fc += *fv;
        }
        fc *= 0.125;
        s >>= 1;
        if s == 0 {
            return fc;
        }
        let mut branch: usize = 0;
        for i in 0..3 {
            v[i] = beg[i].wrapping_add(s);
            if t[i] > v[i] {
                branch |= 1 << i;
            }
        }
        fc += s as f64 * EPSILON * frand3(v[0], v[1], v[2]);
        fval[!branch & 7] = fc;
        for i in 0..3 {
            if branch & (1 << i) != 0 {
                v[i] = v[i].wrapping_add(s);
            } else {
                v[i] = v[i].wrapping_sub(s);
            }
            let mut fc = 0.0;
            for (j, fv) in fval.iter().enumerate() {
                if !(j ^ branch) & (1 << i) != 0 {
                    fc += *fv;
                }
            }
            fc = 0.25 * fc + s as f64 * EPSILON * frand3(v[0], v[1], v[2]);
            fval[!(branch ^ (1 << i)) & 7] = fc;
            v[i] = beg[i].wrapping_add(s);
        }
        for i in 0..3 {
            let mut j = i + 1;
            if j == 3 {
                j = 0;
            }
            if branch & (1 << j) != 0 {
                v[j] = v[j].wrapping_add(s);
            } else {
                v[j] = v[j].wrapping_sub(s);
            }
            j += 1;
            if j == 3 {
                j = 0;
            }
            if branch & (1 << j) != 0 {
                v[j] = v[j].wrapping_add(s);
            } else {
                v[j] = v[j].wrapping_sub(s);
            }
            let mut fc = fval[branch & !(1 << i)];
            fc += fval[branch | (1 << i)];
            fc = 0.5 * fc + s as f64 * EPSILON * frand3(v[0], v[1], v[2]);
            fval[branch ^ (1 << i)] = fc;
            let mut j = i + 1;
            if j == 3 {
                j = 0;
            }
            v[j] = beg[j].wrapping_add(s);
            j += 1;
            if j == 3 {
                j = 0;
            }
            v[j] = beg[j].wrapping_add(s);
        }
        for i in 0..3 {
            if branch & (1 << i) != 0 {
                beg[i] = beg[i].wrapping_add(s);
            }
        }
    }
}

/// `noise3` (i = 3) and its partial derivatives `noise3x/y/z` (i = 0, 1, 2).
pub fn noise3(x: f64, y: f64, z: f64, i: usize) -> f64 {
    let f3 = perlin_noise(x, y, z);
    let fc = match i {
        0 => perlin_noise(x - EPSILON, y, z),
        1 => perlin_noise(x, y - EPSILON, z),
        2 => perlin_noise(x, y, z - EPSILON),
        _ => return f3,
    };
    (f3 - fc) / EPSILON
}

fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6. - 15.) + 10.)
}
fn lerp(t: f64, a: f64, b: f64) -> f64 {
    a + t * (b - a)
}
fn grad(hash: i32, x: f64, y: f64, z: f64) -> f64 {
    let h = hash & 15;
    let u = if h < 8 { x } else { y };
    let v = if h < 4 {
        y
    } else if h == 12 || h == 14 {
        x
    } else {
        z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}

const PERM: [i32; 256] = [
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69, 142, 8, 99, 37,
    240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219, 203, 117, 35, 11, 32, 57, 177,
    33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175, 74, 165, 71, 134, 139, 48, 27, 166, 77, 146,
    158, 231, 83, 111, 229, 122, 60, 211, 133, 230, 220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25,
    63, 161, 1, 216, 80, 73, 209, 76, 132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100,
    109, 198, 173, 186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163, 70, 221, 153,
    101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232, 178, 185, 112, 104, 218,
    246, 97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162, 241, 81, 51, 145, 235, 249, 14, 239, 107,
    49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204, 176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205,
    93, 222, 114, 67, 29, 24, 72, 243, 141, 128, 195, 78, 66, 215, 61, 156, 180,
];

#[inline]
fn p(i: i32) -> i32 {
    PERM[(i & 0xff) as usize]
}

/// C `(int)x` for doubles (saturating instead of undefined out of range).
fn c_int(x: f64) -> i32 {
    x as i32
}

fn perlin_noise(x: f64, y: f64, z: f64) -> f64 {
    let mut xi = c_int(x).wrapping_sub((x < 0.0) as i32);
    let mut yi = c_int(y).wrapping_sub((y < 0.0) as i32);
    let mut zi = c_int(z).wrapping_sub((z < 0.0) as i32);
    let x = x - xi as f64;
    let y = y - yi as f64;
    let z = z - zi as f64;
    xi &= 0xff;
    yi &= 0xff;
    zi &= 0xff;
    let u = fade(x);
    let v = fade(y);
    let w = fade(z);
    let a = p(xi) + yi;
    let aa = p(a) + zi;
    let ab = p(a + 1) + zi;
    let b = p(xi + 1) + yi;
    let ba = p(b) + zi;
    let bb = p(b + 1) + zi;
    lerp(
        w,
        lerp(
            v,
            lerp(u, grad(p(aa), x, y, z), grad(p(ba), x - 1., y, z)),
            lerp(u, grad(p(ab), x, y - 1., z), grad(p(bb), x - 1., y - 1., z)),
        ),
        lerp(
            v,
            lerp(u, grad(p(aa + 1), x, y, z - 1.), grad(p(ba + 1), x - 1., y, z - 1.)),
            lerp(u, grad(p(ab + 1), x, y - 1., z - 1.), grad(p(bb + 1), x - 1., y - 1., z - 1.)),
        ),
    )
}
