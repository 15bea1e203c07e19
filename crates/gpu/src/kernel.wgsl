// Candela GPU megakernel (template). The host (`shader.rs`) replaces the
// CONSTS marker below with the layout constants and keeps or drops the
// `//#if NAME` ... `//#endif` blocks according to the features present, so
// every scene gets a kernel specialised to its surface kinds and materials.
//
// Function names follow the CPU renderer (crates/render) and Radiance:
// rayorigin (Ray::child), localhit, raytrace, sourcehit, m_normal,
// shade_normal, dirnorm, gaussamp, m_glass, m_dielectric, m_light, direct,
// partitions/flt_partit, sample_dir, multambient/samp_hemi/ambsample,
// perpendicular, and the PCG32 stream of rng.rs.
//
// Coordinates: f32, relative to the scene cube centre (see docs/gpu.md).

//{{CONSTS}}

const FTINY: f32 = 1e-7;
const FHUGE: f32 = 1e10;
const PI: f32 = 3.14159265358979;
const NONE: u32 = 0xffffffffu;

// ray types (ray.rs)
const PRIMARY: u32 = 1u;
const RSHADOW: u32 = 2u;
const REFLECTED: u32 = 4u;
const REFRACTED: u32 = 8u;
const TRANS: u32 = 16u;
const RAMBIENT: u32 = 32u;
const RSPECULAR: u32 = 64u;
const TSHADOW: u32 = 128u;
const TAMBIENT: u32 = 256u;
const TSPECULAR: u32 = 512u;
const SHADOW: u32 = 130u;
const AMBIENT: u32 = 288u;
const SPECULAR: u32 = 576u;
const RAYREFL: u32 = 102u;

// surface kinds (candela_geom::SurfKind)
const K_POLY: u32 = 0u;
const K_SPHERE: u32 = 1u;
const K_BUBBLE: u32 = 2u;
const K_CONE: u32 = 3u;
const K_CUP: u32 = 4u;
const K_CYL: u32 = 5u;
const K_TUBE: u32 = 6u;
const K_RING: u32 = 7u;
const K_INST: u32 = 8u;
const K_MESHTRI: u32 = 9u;

// material types (pack.rs)
const M_VOID: u32 = 0u;
const M_NORMAL: u32 = 1u;
const M_GLASS: u32 = 2u;
const M_DIELECTRIC: u32 = 3u;
const M_LIGHT: u32 = 4u;
const M_ILLUM: u32 = 5u;
const M_GLOW: u32 = 6u;
const M_ASHIK: u32 = 7u;
const M_ANISO: u32 = 8u;
const M_MIX: u32 = 9u;
const M_ANTI: u32 = 12u;     // antimatter (antimatter.wgsl)
const M_MIRROR: u32 = 13u;   // mirror (m_mirror.wgsl)

// source flags (source.rs)
const SDISTANT: u32 = 1u;
const SFLAT: u32 = 2u;
const SCIR: u32 = 4u;
const SSPOT: u32 = 16u;
const SPROX: u32 = 32u;
const SSKIP: u32 = 64u;
const SVIRTUAL: u32 = 128u;

// normal.c specular flags
const SP_REFL: u32 = 1u;
const SP_TRAN: u32 = 2u;
const SP_PURE: u32 = 4u;
const SP_FLAT: u32 = 8u;
const SP_RBLT: u32 = 16u;
const SP_TBLT: u32 = 32u;
const FRESTHRESH: f32 = 0.017999;
const MAXSPART: i32 = 64;

struct Params {
    nrays: u32,
    mode: u32,      // 0 value, 1 irradiance at origin (-I), 2 cast only
    ab: i32,
    ad: i32,
    lr: i32,
    lw: f32,
    dt: f32,
    ds: f32,
    dj: f32,
    st: f32,
    ss: f32,
    flags: u32,     // bit0 dv, bit1 backvis, bit2 -i (irradiance at the first surface), bit3 effective lengths wanted,
                    // bit4 replay (ambient at P.defer from RVAL, see `multambient`)
    av: vec3f,
    eps: f32,       // intersection epsilon (scene-scale dependent)
    cube_size: f32,
    nsrc: u32,
    npass: u32,     // render: 0 first dispatch of a batch, else a resumed one
    budget: u32,    // render: loop iterations per thread and dispatch before it saves its state
    split: u32,     // render: threads per primary ray (each takes every split-th cell of the first hemispheres)
    defer: i32,     // render: ambient evaluations at this level become queries (QOUT); -1 none
    qcap: u32,      // render: capacity of QOUT
    dc: f32,        // -dc (the -dt test's look-ahead: ncnts^dc candidates)
    bench_n: u32,       // bench: rays traced per thread
    bench_mode: u32,    // bench: 0 primary (jittered), 1 diffuse (cosine about the hit normal)
    bench_jitter: f32,  // bench, primary: direction jitter (0: the input ray itself)
    pad3: u32,
}

struct RayIn {
    org: vec3f,
    rmax: f32,
    dir: vec3f,
    valid: u32,     // bit 0: a ray (zero direction: none); bits 16..: this thread's share k < P.split
    rng: vec4u,     // state lo, hi, inc lo, hi
}

struct RayOut {
    value: vec3f,
    dist: f32,
    point: vec3f,
    failed: u32,
    normal: vec3f,
    obj: u32,
    modifier: u32,
    surf: u32,
    inst: u32,
    deff: f32,      // render: the effective distance (`raydistance`, see `dn_distance`); else dist
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> NODES: array<vec4f>;
@group(0) @binding(2) var<storage, read> D: array<u32>;
@group(0) @binding(3) var<storage, read> RAYS: array<RayIn>;
@group(0) @binding(4) var<storage, read_write> OUT: array<RayOut>;

fn df(i: u32) -> f32 { return bitcast<f32>(D[i]); }
fn dv3(i: u32) -> vec3f { return vec3f(df(i), df(i + 1u), df(i + 2u)); }

// ---------------------------------------------------------------- rng.rs
var<private> rs: vec4u;   // PCG32 state (lo, hi) and increment (lo, hi)
var<private> fail: u32;   // 0 ok, else the first reason (FAIL_*)
const FAIL_BVH_INST: u32 = 1u;   // instance BVH stack overflow
const FAIL_BVH: u32 = 2u;        // top-level BVH stack overflow
const FAIL_STACK: u32 = 3u;      // ray-tree stack overflow
const FAIL_SHADOW: u32 = 4u;     // shadow chain longer than 32 surfaces
const FAIL_ITEMS: u32 = 5u;      // more than MAXITEMS items
const FAIL_NONFINITE: u32 = 6u;  // non-finite value
const FAIL_LIMIT: u32 = 7u;      // the driver's loop limiter stopped the dispatch
const FAIL_RECURSION: u32 = 8u;  // a pattern function recursed deeper than pack::PAT_RECURSION
const FAIL_PATCTX: u32 = 9u;     // a pattern set the srcvalue / shadow_trans copy of pat_value was not built for
const FAIL_REPLAY: u32 = 10u;    // a replay met other ambient evaluations than the ray's first trace noted
// loop iterations of this thread in this dispatch (every loop counts, see P.budget)
var<private> work: u32;
fn set_fail(why: u32) { if (fail == 0u) { fail = why; } }

fn mul32(a: u32, b: u32) -> vec2u {
    let a0 = a & 0xffffu; let a1 = a >> 16u;
    let b0 = b & 0xffffu; let b1 = b >> 16u;
    let p00 = a0 * b0; let p01 = a0 * b1; let p10 = a1 * b0; let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    return vec2u((p00 & 0xffffu) | (mid << 16u), p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u));
}

/// Next 32 random bits (`Rng::next_u32`).
fn next_u32() -> u32 {
    let lo = rs.x; let hi = rs.y;
    // state = old * 6364136223846793005 + inc
    let m = mul32(lo, 0x4C957F2Du);
    let nhi = m.y + lo * 0x5851F42Du + hi * 0x4C957F2Du;
    let slo = m.x + rs.z;
    let carry = select(0u, 1u, slo < m.x);
    rs.x = slo;
    rs.y = nhi + rs.w + carry;
    // xs = ((old >> 18) ^ old) >> 27 ; rot = old >> 59
    let s_lo = ((lo >> 18u) | (hi << 14u)) ^ lo;
    let s_hi = (hi >> 18u) ^ hi;
    let xs = (s_lo >> 27u) | (s_hi << 5u);
    let rot = hi >> 27u;
    return (xs >> rot) | (xs << ((32u - rot) & 31u));
}

/// Uniform in [0,1) (`Rng::f64`: consumes two outputs, keeps 24 bits).
fn rand() -> f32 {
    let a = next_u32() >> 5u;
    let b = next_u32();
    return f32(a >> 3u) * (1.0 / 16777216.0);
}

/// A 32-bit integer hash (lowbias32), for random numbers keyed by a value.
fn mix32(x: u32) -> u32 {
    var h = x;
    h ^= h >> 16u; h *= 0x7FEB352Du;
    h ^= h >> 15u; h *= 0x846CA68Bu;
    h ^= h >> 16u;
    return h;
}

/// Uniform integer below n (`Rng::below`).
fn below(n: u32) -> u32 { return mul32(next_u32(), n).y; }

// ---------------------------------------------------------------- colour
fn bright(c: vec3f) -> f32 { return dot(c, vec3f(0.265074126, 0.670114631, 0.064811243)); }
fn intens(c: vec3f) -> f32 { return max(c.x, max(c.y, c.z)); }
fn cmean(c: vec3f) -> f32 { return (c.x + c.y + c.z) / 3.0; }

// ---------------------------------------------------------------- intersection
struct Best {
    t: f32,
    surf: u32,      // global surface index
    inst: u32,      // instance record index, NONE at top level
    modifier: u32,
    rod: f32,
    normal: vec3f,  // world (rebased frame) geometric normal
    kind: u32,
    sn: vec3f,      // a mesh's smoothed normal, world frame (zero: none)
}

fn rank(m: u32) -> u32 {
    if (m == NONE) { return 0u; }
    return D[OFF_MODMAP + m] >> 24u;
}

/// Should a hit at `t` replace the best (`World::better`, with an f32 tie band).
fn better(b: Best, t: f32, rod: f32, m: u32) -> bool {
    let tie = P.eps + 1e-6 * t;
    if (t <= P.eps || t > b.t + tie) { return false; }
    if (b.surf == NONE) { return true; }
    if (t < b.t - tie) { return true; }
    let rn = rank(m); let ro = rank(b.modifier);
    if (rn != ro) { return rn > ro; }
    if ((rod > 0.0) != (b.rod > 0.0)) { return rod > 0.0; }
    let mo = select(i32(b.modifier), -1, b.modifier == NONE);
    let mn = select(i32(m), -1, m == NONE);
    return mn > mo;
}

struct LHit { ok: bool, t: f32, n: vec3f, sn: vec3f }   // sn: a mesh's interpolated normal (zero: none)

fn no_hit() -> LHit { return LHit(false, 0.0, vec3f(0.0), vec3f(0.0)); }

// inface: crossing test in the plane of the dominant axis. The hit point is f32, so a
// ray through the edge two polygons share (a room's corner) can land a rounding error
// outside both, where the CPU's f64 finds one of them: a point outside but within
// `tol` of an edge counts as inside (the nearer-hit rule `better` then picks one).
fn inface(p: vec3f, first: u32, nv: u32, axis: u32, tol: f32) -> bool {
    let xi = (axis + 1u) % 3u;
    let yi = (xi + 1u) % 3u;
    let x = p[xi]; let y = p[yi];
    var ncross = 0u;
    var p0 = dv3(OFF_VERT + 3u * (first + nv - 1u));
    var lo = vec2f(FHUGE); var hi = vec2f(-FHUGE);
    for (var k = 0u; k < nv; k++) {
        work++;
        let p1 = dv3(OFF_VERT + 3u * (first + k));
        let q1 = vec2f(p1[xi], p1[yi]);
        lo = min(lo, q1); hi = max(hi, q1);
        if ((p0[yi] > y) != (p1[yi] > y)) {
            let tst = select(0u, 1u, p0[xi] > x) + select(0u, 1u, p1[xi] > x);
            if (tst == 2u) {
                ncross++;
            } else if (tst == 1u) {
                let pa = (p0[yi] - y) * (p1[xi] - x);
                let pb = (p0[xi] - x) * (p1[yi] - y);
                if ((p1[yi] > p0[yi]) != (pa > pb)) { ncross++; }
            }
        }
        p0 = p1;
    }
    if ((ncross & 1u) == 1u) { return true; }
    let q = vec2f(x, y);
    if (any(q < lo - vec2f(tol)) || any(q > hi + vec2f(tol))) { return false; }
    // near an edge? (distance to each edge, in the projection plane)
    var a = dv3(OFF_VERT + 3u * (first + nv - 1u));
    for (var k = 0u; k < nv; k++) {
        work++;
        let b = dv3(OFF_VERT + 3u * (first + k));
        let qa = vec2f(a[xi], a[yi]);
        let d = vec2f(b[xi], b[yi]) - qa;
        let dd = dot(d, d);
        let s = select(0.0, clamp(dot(q - qa, d) / dd, 0.0, 1.0), dd > 0.0);
        let e = q - qa - s * d;
        if (dot(e, e) <= tol * tol) { return true; }
        a = b;
    }
    return false;
}

fn hit_polygon(i: u32, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let b = OFF_POLY + 8u * i;
    let n = dv3(b);
    let rdot = -dot(dir, n);
    if (abs(rdot) <= 1e-7) { return no_hit(); }
    let t = (dot(org, n) - df(b + 3u)) / rdot;
    if (t <= eps || t > tmax + eps) { return no_hit(); }
    let p = org + dir * t;
    // the hit point's rounding: a few ulps of its coordinates and of the distance
    let tol = 4e-7 * (max(max(abs(p.x), abs(p.y)), abs(p.z)) + t);
    if (!inface(p, D[b + 4u], D[b + 5u], D[b + 6u], tol)) { return no_hit(); }
    return LHit(true, t, n, vec3f(0.0));
}

/// Roots of `a t² + b t + c` as (r0, r1, count), the numerically stable way.
fn quadratic(a: f32, b: f32, c: f32) -> vec3f {
    let hb = 0.5 * b;
    return quadratic_d(a, hb, c, hb * hb - a * c);
}

/// `quadratic(a, 2 hb, c)` with the discriminant `hb² - ac` given (computed without
/// cancellation by the caller).
fn quadratic_d(a: f32, hb: f32, c: f32, disc: f32) -> vec3f {
    if (abs(a) <= 1e-12) {
        // linear
        if (abs(hb) > 5e-13) { return vec3f(-c / (2.0 * hb), 0.0, 1.0); }
        return vec3f(0.0);
    }
    if (disc < 0.0) { return vec3f(0.0); }
    let d = sqrt(disc);
    // q/a and c/q: exact near-zero roots
    let q = -(hb + select(-d, d, hb >= 0.0));
    var r0: f32; var r1: f32;
    if (q == 0.0) { r0 = 0.0; r1 = 0.0; } else { r0 = q / a; r1 = c / q; }
    return vec3f(min(r0, r1), max(r0, r1), 2.0);
}

fn hit_sphere(i: u32, inward: bool, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let s = vec4f(dv3(OFF_SPHERE + 4u * i), df(OFF_SPHERE + 4u * i + 3u));
    let oc = org - s.xyz;
    // the stable quadratic (roots q/a and c/q: exact near-zero roots for rays leaving the
    // surface) with its discriminant b² - ac computed as a·(r² - |l|²), l = oc - dir·b/a
    // the closest approach: no cancellation of |oc|² (the plain b² - ac loses ~12 bits
    // of f32 at grazing hits from afar)
    let a = dot(dir, dir);
    let hb = dot(oc, dir);
    let c = dot(oc, oc) - s.w * s.w;
    let l = oc - dir * (hb / a);
    let disc = (s.w * s.w - dot(l, l)) * a;
    if (disc < 0.0) { return no_hit(); }
    let sq = sqrt(disc);
    let q = -(hb + select(-sq, sq, hb >= 0.0));
    var r0 = 0.0; var r1 = 0.0;
    // a ray that starts on the sphere within f32 rounding (c ~ 0: a child of a hit on
    // it) has the root c/q ~ 0 at itself: dropped, the other root is the real one
    // (f32 put it above eps on grazing shadow rays; the CPU's f64 never sees it)
    let onsurf = abs(c) <= 1e-6 * s.w * (length(org) + 2.0 * s.w);
    if (q != 0.0) { r0 = q / a; r1 = select(c / q, -1.0, onsurf); }
    let t0 = min(r0, r1); let t1 = max(r0, r1);
    var t = -1.0;
    if (t0 > eps) { t = t0; } else if (t1 > eps) { t = t1; }
    if (t < 0.0 || t > tmax + eps) { return no_hit(); }
    let rr = select(s.w, -s.w, inward);
    return LHit(true, t, (org + dir * t - s.xyz) / rr, vec3f(0.0));
}

fn hit_cone(i: u32, kind: u32, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let b = OFF_CONE + 10u * i;
    let p0 = dv3(b); let ax = dv3(b + 3u);
    let len = df(b + 6u); let r0 = df(b + 7u); let r1 = df(b + 8u); let slant = df(b + 9u);
    let w = org - p0;
    let dh = dot(dir, ax); let wh = dot(w, ax);
    let dp = dir - ax * dh; let wp = w - ax * wh;
    let is_cone = kind == K_CONE || kind == K_CUP;
    let k = select(0.0, (r1 - r0) / len, is_cone);
    let rr = r0 + k * wh;
    let qa = dot(dp, dp) - k * k * dh * dh;
    let qb = dot(wp, dp) - k * dh * rr;
    let qc = dot(wp, wp) - rr * rr;
    // the discriminant qb² - qa·qc is the same for the ray re-parametrised from any of its
    // points: computed from its closest approach to the axis it has no cancellation of
    // |wp|² (from afar, a thin cylinder's qc lost most of its f32 bits: shading points
    // 2e-4 off the surface, inside it, shadowed by it); the roots keep the stable
    // q/a, c/q form of `quadratic` (exact near-zero roots for rays leaving the surface)
    let pp = dot(dp, dp);
    let ts = select(0.0, -dot(wp, dp) / pp, pp > 1e-12);
    let w2 = w + dir * ts;
    let wh2 = dot(w2, ax);
    let wp2 = w2 - ax * wh2;
    let rr2 = r0 + k * wh2;
    let qb2 = dot(wp2, dp) - k * dh * rr2;
    let q = quadratic_d(qa, qb, qc, qb2 * qb2 - qa * (dot(wp2, wp2) - rr2 * rr2));
    let inward = kind == K_CUP || kind == K_TUBE;
    for (var m = 0u; m < u32(q.z); m++) {
        work++;
        let t = select(q.x, q.y, m == 1u);
        if (t <= eps) { continue; }
        if (t > tmax + eps) { break; }
        let rel = org + dir * t - p0;
        let h = dot(rel, ax);
        if (h < 0.0 || h > len) { continue; }
        let radial = rel - ax * h;
        var n: vec3f;
        if (is_cone) {
            let rad = r0 + h * (r1 - r0) / len;
            if (rad <= 0.0) { continue; }
            n = (radial / rad * len - ax * (r1 - r0)) / slant;
        } else {
            n = radial / r0;
        }
        if (inward) { n = -n; }
        return LHit(true, t, normalize(n), vec3f(0.0));
    }
    return no_hit();
}

fn hit_ring(i: u32, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let b = OFF_RING + 8u * i;
    let c = dv3(b); let n = dv3(b + 3u); let r0 = df(b + 6u); let r1 = df(b + 7u);
    let dn = dot(dir, n);
    if (abs(dn) <= 1e-7) { return no_hit(); }
    let t = dot(c - org, n) / dn;
    if (t <= eps || t > tmax + eps) { return no_hit(); }
    let p = org + dir * t - c;
    let pn = dot(p, n);
    let d2 = dot(p, p) - pn * pn;
    if (d2 > r1 * r1 || d2 < r0 * r0) { return no_hit(); }
    return LHit(true, t, n, vec3f(0.0));
}

fn hit_meshtri(i: u32, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let b = OFF_MTRI + 8u * i;
    let n = dv3(b + 4u);
    let rdot = -dot(dir, n);
    if (abs(rdot) <= 1e-7) { return no_hit(); }
    let t = (dot(org, n) - df(b + 7u)) / rdot;
    if (t <= eps || t > tmax + eps) { return no_hit(); }
    let p = org + dir * t;
    let a = dv3(OFF_MVERT + 3u * D[b]);
    let e1 = dv3(OFF_MVERT + 3u * D[b + 1u]) - a;
    let e2 = dv3(OFF_MVERT + 3u * D[b + 2u]) - a;
    let q = p - a;
    let d00 = dot(e1, e1); let d01 = dot(e1, e2); let d11 = dot(e2, e2);
    let d20 = dot(q, e1); let d21 = dot(q, e2);
    let den = d00 * d11 - d01 * d01;
    if (den == 0.0) { return no_hit(); }
    let b1 = (d11 * d20 - d01 * d21) / den;
    let b2 = (d00 * d21 - d01 * d20) / den;
    let e = 1e-6;
    if (b1 < -e || b2 < -e || b1 + b2 > 1.0 + e) { return no_hit(); }
    // Phong smoothing (World::intersect): the vertex normals interpolated, if all three exist
    let n0 = dv3(OFF_MNRM + 3u * D[b]); let n1 = dv3(OFF_MNRM + 3u * D[b + 1u]); let n2 = dv3(OFF_MNRM + 3u * D[b + 2u]);
    var sn = vec3f(0.0);
    if (any(n0 != vec3f(0.0)) && any(n1 != vec3f(0.0)) && any(n2 != vec3f(0.0))) {
        let m = n0 * (1.0 - b1 - b2) + n1 * b1 + n2 * b2;
        let l = length(m);
        if (l > 0.0) { sn = m / l; }
    }
    return LHit(true, t, n, sn);
}

/// One primitive (not an instance) by global surface index.
fn hit_prim(si: u32, org: vec3f, dir: vec3f, tmax: f32, eps: f32) -> LHit {
    let kind = D[OFF_SURF + 4u * si];
    let idx = D[OFF_SURF + 4u * si + 1u];
    switch kind {
//#if POLY
        case 0u: { return hit_polygon(idx, org, dir, tmax, eps); }
//#endif
//#if SPHERE
        case 1u, 2u: { return hit_sphere(idx, kind == K_BUBBLE, org, dir, tmax, eps); }
//#endif
//#if CONE
        case 3u, 4u, 5u, 6u: { return hit_cone(idx, kind, org, dir, tmax, eps); }
//#endif
//#if RING
        case 7u: { return hit_ring(idx, org, dir, tmax, eps); }
//#endif
//#if MESH
        case 9u: { return hit_meshtri(idx, org, dir, tmax, eps); }
//#endif
        default: { return no_hit(); }
    }
}

fn box_hit(ni: u32, org: vec3f, inv: vec3f, tmax: f32) -> f32 {
    let a = NODES[2u * ni]; let b = NODES[2u * ni + 1u];
    let t0 = (a.xyz - org) * inv;
    let t1 = (b.xyz - org) * inv;
    let tn = min(t0, t1); let tf = max(t0, t1);
    let tnear = max(max(tn.x, tn.y), max(tn.z, 0.0));
    let tfar = min(min(tf.x, tf.y), min(tf.z, tmax));
    if (tnear <= tfar * 1.000001 + 1e-30) { return tnear; }
    return -1.0;
}

fn safe_inv(d: vec3f) -> vec3f {
    var r: vec3f;
    for (var k = 0; k < 3; k++) { work++; r[k] = select(1.0 / d[k], select(-1e30, 1e30, d[k] >= 0.0), abs(d[k]) < 1e-30); }
    return r;
}

const STACK: u32 = 48u;

/// Nearest hit inside geometry `root` (an instanced octree or mesh), local frame.
/// `b.t` is in local units on entry and exit.
fn traverse_inst(root: u32, org: vec3f, dir: vec3f, ovr: u32, inst: u32, skip: u32, skip_inst: u32, eps: f32, b: ptr<function, Best>) {
    var stack: array<u32, STACK>;
    var sp = 1u;
    stack[0] = root;
    let inv = safe_inv(dir);
    while (sp > 0u) {
        work++;
        sp--;
        let ni = stack[sp];
        if (box_hit(ni, org, inv, (*b).t + eps) < 0.0) { continue; }
        let nm = bitcast<vec2u>(vec2f(NODES[2u * ni].w, NODES[2u * ni + 1u].w));
        if (nm.y == 0u) {
            let l = nm.x; let r = l + 1u;
            let dl = box_hit(l, org, inv, (*b).t + eps);
            let dr = box_hit(r, org, inv, (*b).t + eps);
            if (sp + 2u > STACK) { set_fail(FAIL_BVH_INST); continue; }
            if (dl >= 0.0 && dr >= 0.0) {
                if (dl <= dr) { stack[sp] = r; stack[sp + 1u] = l; } else { stack[sp] = l; stack[sp + 1u] = r; }
                sp += 2u;
            } else if (dl >= 0.0) { stack[sp] = l; sp++; } else if (dr >= 0.0) { stack[sp] = r; sp++; }
            continue;
        }
        for (var k = 0u; k < nm.y; k++) {
            work++;
            let si = D[OFF_PRIM + nm.x + k];
            if (si == skip && inst == skip_inst) { continue; }
            let h = hit_prim(si, org, dir, (*b).t, eps);
            if (!h.ok) { continue; }
            var m = D[OFF_SURF + 4u * si + 3u];
            if (ovr != NONE) { m = ovr; }
            let rod = -dot(dir, h.n);
            if (!better(*b, h.t, rod, m)) { continue; }
            (*b).t = h.t; (*b).surf = si; (*b).inst = inst; (*b).modifier = m; (*b).rod = rod;
            (*b).normal = h.n; (*b).kind = D[OFF_SURF + 4u * si]; (*b).sn = h.sn;
        }
    }
}

fn xf_point(base: u32, p: vec3f) -> vec3f {
    return vec3f(dot(dv3(base), p) + df(base + 3u), dot(dv3(base + 4u), p) + df(base + 7u), dot(dv3(base + 8u), p) + df(base + 11u));
}
fn xf_vec(base: u32, v: vec3f) -> vec3f {
    return vec3f(dot(dv3(base), v), dot(dv3(base + 4u), v), dot(dv3(base + 8u), v));
}

/// Nearest hit in the world (`World::intersect`), rebased frame.
fn world_intersect(org: vec3f, dir: vec3f, tmax: f32, skip: u32, skip_inst: u32) -> Best {
    var b = Best(tmax, NONE, NONE, NONE, 1.0, vec3f(0.0), 0u, vec3f(0.0));
    var stack: array<u32, STACK>;
    var sp = 1u;
    stack[0] = 0u;
    let inv = safe_inv(dir);
    while (sp > 0u) {
        work++;
        sp--;
        let ni = stack[sp];
        if (box_hit(ni, org, inv, b.t + P.eps) < 0.0) { continue; }
        let nm = bitcast<vec2u>(vec2f(NODES[2u * ni].w, NODES[2u * ni + 1u].w));
        if (nm.y == 0u) {
            let l = nm.x; let r = l + 1u;
            let dl = box_hit(l, org, inv, b.t + P.eps);
            let dr = box_hit(r, org, inv, b.t + P.eps);
            if (sp + 2u > STACK) { set_fail(FAIL_BVH); continue; }
            if (dl >= 0.0 && dr >= 0.0) {
                if (dl <= dr) { stack[sp] = r; stack[sp + 1u] = l; } else { stack[sp] = l; stack[sp + 1u] = r; }
                sp += 2u;
            } else if (dl >= 0.0) { stack[sp] = l; sp++; } else if (dr >= 0.0) { stack[sp] = r; sp++; }
            continue;
        }
        for (var k = 0u; k < nm.y; k++) {
            work++;
            let si = D[OFF_PRIM + nm.x + k];
            let kind = D[OFF_SURF + 4u * si];
//#if INST
            if (kind == K_INST) {
                let ii = D[OFF_SURF + 4u * si + 1u];
                let ib = OFF_INST + 28u * ii;
                let lo = xf_point(ib, org);
                var ld = xf_vec(ib, dir);
                let len = length(ld);
                if (len == 0.0) { continue; }
                ld = ld / len;
                var sub = Best(b.t * len, NONE, NONE, NONE, 1.0, vec3f(0.0), 0u, vec3f(0.0));
                traverse_inst(D[ib + 24u], lo, ld, D[ib + 25u], ii, skip, skip_inst, P.eps * len, &sub);
                if (sub.surf != NONE) {
                    let tw = sub.t / len;
                    let nw = normalize(xf_vec(ib + 12u, sub.normal));
                    let rod = -dot(dir, nw);
                    if (better(b, tw, rod, sub.modifier)) {
                        b = sub; b.t = tw; b.normal = nw; b.rod = rod;
                        if (any(sub.sn != vec3f(0.0))) { b.sn = normalize(xf_vec(ib + 12u, sub.sn)); }
                    }
                }
                continue;
            }
//#endif
            if (si == skip && skip_inst == NONE) { continue; }
            let h = hit_prim(si, org, dir, b.t, P.eps);
            if (!h.ok) { continue; }
            let m = D[OFF_SURF + 4u * si + 3u];
            let rod = -dot(dir, h.n);
            if (!better(b, h.t, rod, m)) { continue; }
            b.t = h.t; b.surf = si; b.inst = NONE; b.modifier = m; b.rod = rod; b.normal = h.n; b.kind = kind; b.sn = h.sn;
        }
    }
    return b;
}

// ---------------------------------------------------------------- cast-only entry (tests)
@compute @workgroup_size(WG)
fn cast_main(@builtin(global_invocation_id) gid: vec3u) {
    let i = gid.x;
    if (i >= P.nrays) { return; }
    fail = 0u;
    let ri = RAYS[i];
    var o: RayOut;
    o.obj = NONE; o.modifier = NONE; o.surf = NONE; o.inst = NONE; o.dist = FHUGE;
    if (ri.valid != 0u) {
        let tmax = select(FHUGE, ri.rmax, ri.rmax > FTINY);
        let b = world_intersect(ri.org, ri.dir, tmax, NONE, NONE);
        if (b.surf != NONE) {
            o.dist = b.t; o.point = ri.org + ri.dir * b.t; o.normal = b.normal;
            o.obj = D[OFF_SURF + 4u * b.surf + 2u]; o.modifier = b.modifier; o.surf = b.surf; o.inst = b.inst;
        }
    }
    o.failed = fail;
    o.deff = o.dist;
    OUT[i] = o;
}

//#if BENCH
// ---------------------------------------------------------------- traversal benchmark (GpuIntersector::bench)
// Each thread traces P.bench_n rays derived from its input ray, counting only hits, and
// writes one record: OUT.obj = hits, OUT.dist = sum of hit distances (checksum),
// OUT.surf = rays traced (less than bench_n: the driver's loop limiter), OUT.failed = fail code.
// bench_mode 0 (primary): RAYS[i] is a primary ray; ray k is its direction plus a random offset
//   of up to +-bench_jitter/2 along two perpendicular axes (0: the input ray itself, bounded by rmax),
//   so successive rays of a thread are coherent.
// bench_mode 1 (diffuse): RAYS[i].org is a hit point, .dir the hit normal facing the incoming ray,
//   rng.z the surface hit and rng.w its instance (skipped if planar, as rayorigin does); the rays
//   are cosine-distributed about the normal, unbounded.
// Random numbers: the kernel's PCG32 (`rand`), state rng.xy, increment from the thread index.

/// Orthonormal basis vectors perpendicular to unit `n` (Duff et al. 2017, branchless).
fn onb(n: vec3f) -> mat2x3f {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    return mat2x3f(vec3f(1.0 + s * n.x * n.x * a, s * b, -s * n.x), vec3f(b, s + n.y * n.y * a, -n.y));
}

@compute @workgroup_size(WG)
fn bench_main(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let i = gid.x + gid.y * nwg.x * WG;
    if (i >= P.nrays) { return; }
    fail = 0u;
    work = 0u;
    let ri = RAYS[i];
    var hits = 0u;
    var tsum = 0.0;
    var done = 0u;
    if ((ri.valid & 1u) != 0u) {
        rs = vec4u(ri.rng.x, ri.rng.y, (i << 1u) | 1u, i >> 31u);
        let diffuse = P.bench_mode == 1u;
        let n = ri.dir;
        let uv = onb(n);
        var skip = NONE;
        var skip_inst = NONE;
        var tmax = FHUGE;
        if (diffuse) {
            let s = ri.rng.z;
            if (s != NONE) {
                let kind = D[OFF_SURF + 4u * s];
                if (kind == K_POLY || kind == K_RING || kind == K_MESHTRI) { skip = s; skip_inst = ri.rng.w; }
            }
        } else if (ri.rmax > FTINY) {
            tmax = ri.rmax;
        }
        for (var k = 0u; k < P.bench_n; k++) {
            var d = n;
            if (diffuse) {
                let phi = 2.0 * PI * rand();
                let r2 = rand();
                let st = sqrt(r2);
                d = normalize(uv[0] * (cos(phi) * st) + uv[1] * (sin(phi) * st) + n * sqrt(max(0.0, 1.0 - r2)));
            } else if (P.bench_jitter > 0.0) {
                d = normalize(n + (uv[0] * (rand() - 0.5) + uv[1] * (rand() - 0.5)) * P.bench_jitter);
            }
            let b = world_intersect(ri.org, d, tmax, skip, skip_inst);
            if (b.surf != NONE) { hits++; tsum += b.t; }
            done++;
        }
    }
    var o: RayOut;
    o.obj = hits; o.dist = tsum; o.surf = done; o.failed = fail;
    o.modifier = NONE; o.inst = NONE;
    OUT[i] = o;
}
//#endif

//#if RENDER
// ---------------------------------------------------------------- materials and patterns
// material record (16 words): type, pattern, flags, pad, color(3), p0..p8
fn mat_of(m: u32) -> u32 {
    if (m == NONE) { return NONE; }
    let v = D[OFF_MODMAP + m] & 0xffffffu;
    return select(v, NONE, v == 0xffffffu);
}
fn mtype(mi: u32) -> u32 { if (mi == NONE) { return M_VOID; } return D[OFF_MAT + 16u * mi]; }
fn mcol(mi: u32) -> vec3f { return dv3(OFF_MAT + 16u * mi + 4u); }
fn mp(mi: u32, k: u32) -> f32 { return df(OFF_MAT + 16u * mi + 7u + k); }

//#if CALPAT
// The scene's brightfunc/colorfunc functions, generated at scene load by
// candela_cal::wgsl (pack.rs PatFuncs): CalEnv, the cal run time, one function
// per expression, `pat_args` and `pat_value(set, env)`. No loops on this path
// (lavapipe's loop limiter counts loops that masked-off lanes pass, see PatFuncs).
//{{CALPAT}}

const PATW: u32 = 36u;

/// The channels function-file pattern `pi` sees for node `r` (func.rs `RayEnv::new`
/// and `channel`): D, N, P, T, Rdot, S, Tx.., I.., J.., K.., Ts in function space
/// (the instance's local frame first, then the pattern's transform), real arguments.
fn ray_env(pi: u32, r: Node) -> CalEnv {
    var env: CalEnv;
    let b = OFF_PAT + PATW * pi;
    // m[i][*] (row i of the world-to-function matrix) at b+8+3i; as the columns
    // of `a`, a * v = v·m (row-vector convention, as Xform)
    let r0 = dv3(b + 8u); let r1 = dv3(b + 11u); let r2 = dv3(b + 14u);
    let a = mat3x3f(r0, r1, r2);
    var sca = df(b + 6u);
    var p: vec3f; var d: vec3f; var n: vec3f; var t: vec3f;
    var mi = r0; var mj = r1; var mk = r2;
    if (r.inst == NONE) {
        p = a * r.rop + dv3(b + 17u);
        d = a * r.dir;
        n = a * r.ron;
        t = dv3(b + 20u);
    } else {
//#if INST
        // world -> instance local (rows at ib, p·m + t, C absorbed) -> function space
        let ib = OFF_INST + 28u * r.inst;
        p = a * xf_point(ib, r.rop) + dv3(b + 20u);
        d = a * xf_vec(ib, r.dir);
        n = a * xf_vec(ib, r.ron);
        t = a * xf_point(ib, -CENTRE) + dv3(b + 20u);
        let li = vec3f(df(ib), df(ib + 4u), df(ib + 8u));
        let lj = vec3f(df(ib + 1u), df(ib + 5u), df(ib + 9u));
        let lk = vec3f(df(ib + 2u), df(ib + 6u), df(ib + 10u));
        mi = a * li; mj = a * lj; mk = a * lk;
        sca *= length(dv3(ib));
//#endif
    }
    env.chan[0] = d.x / sca; env.chan[1] = d.y / sca; env.chan[2] = d.z / sca;
    env.chan[3] = n.x / sca; env.chan[4] = n.y / sca; env.chan[5] = n.z / sca;
    env.chan[6] = p.x; env.chan[7] = p.y; env.chan[8] = p.z;
    env.chan[9] = (r.dist_before + r.rot) * sca;
    env.chan[10] = clamp(r.rod, -1.0, 1.0);
    env.chan[11] = sca;
    env.chan[12] = t.x; env.chan[13] = t.y; env.chan[14] = t.z;
    env.chan[15] = mi.x / sca; env.chan[16] = mi.y / sca; env.chan[17] = mi.z / sca;
    env.chan[18] = mj.x / sca; env.chan[19] = mj.y / sca; env.chan[20] = mj.z / sca;
    env.chan[21] = mk.x / sca; env.chan[22] = mk.y / sca; env.chan[23] = mk.z / sca;
    env.chan[24] = (r.rot + r.sdb) * sca;
    pat_args(&env, D[b + 5u], D[b + 4u]);
    return env;
}

/// A generated function recursed deeper than it was unrolled (CAL_EDEPTH): the CPU
/// would have computed a value, so the ray fails (FAIL_RECURSION) instead.
fn cal_depth(env: ptr<function, CalEnv>) { if (((*env).err & CAL_EDEPTH) != 0u) { set_fail(FAIL_RECURSION); } }

/// One pattern's factor for node `r` (`shade_one`, Brightfunc / Colorfunc arms).
fn pattern(pi: u32, r: Node) -> vec3f {
    var env = ray_env(pi, r);
    let v = pat_value(D[OFF_PAT + PATW * pi], &env);
    cal_depth(&env);
    return v;
}
//#endif

/// `raytexture` (trace.rs): the factor (pcol) of material `mi`'s pattern for node `r`. Called from three places only
/// (`rayshade_mat`, `srcvalue`, `shadow_trans`): each call site inlines every
/// generated function, so the last two are compiled only where the scene needs them
/// (CALPAT_SRC: a sampled source has a pattern; CALPAT_SHADOW: a patterned material transmits).
fn raytexture(mi: u32, r: Node) -> Tex {
    var t = Tex(vec3f(1.0), vec3f(0.0));
//#if CALPAT
//#if CHAIN
    // several patterns/textures on one material: the chain in order (patterns.wgsl)
    if (D[OFF_MAT + 16u * mi + 1u] != NONE) { t = pat_chain(mi, r); }
//#endif
//#if NOCHAIN
    let pi = D[OFF_MAT + 16u * mi + 1u];
    if (pi != NONE) {
//#if PTEXT
        if (D[OFF_PAT + PATW * pi + 7u] == PK_TEXT) { t.pc = text_pattern(pi, r); return t; }
//#endif
//#if TEX
        if (D[OFF_PAT + PATW * pi + 7u] == 1u) { t.pert = texture(pi, r); return t; }
//#endif
        t.pc = pattern(pi, r);
    }
//#endif
//#endif
    return t;
}

/// What `raytexture` gives a material: the pattern factor (pcol) and the normal
/// perturbation (pert) of a texfunc.
struct Tex { pc: vec3f, pert: vec3f }

//#if TEX
/// A texfunc's perturbation for node `r` (`shade_one`, Texfunc arm): the three
/// functions (generated `tex_value`), mapped by the modifier's forward transform over
/// its scale (record words 24..32, 33), then by the hit instance's (over its scale);
/// zero if an evaluation fails (the CPU counts an error and leaves pert).
fn texture(pi: u32, r: Node) -> vec3f {
    var env = ray_env(pi, r);
    let tv = tex_value(D[OFF_PAT + PATW * pi], &env);
    cal_depth(&env);
    if (tv.w == 0.0) { return vec3f(0.0); }
    let b = OFF_PAT + PATW * pi + 24u;
    var p = (dv3(b) * tv.x + dv3(b + 3u) * tv.y + dv3(b + 6u) * tv.z) / df(b + 9u);
//#if INST
    if (r.inst != NONE) {
        let ib = OFF_INST + 28u * r.inst;
        p = xf_vec(ib + 12u, p) / length(xf_vec(ib + 12u, vec3f(1.0, 0.0, 0.0)));
    }
//#endif
    return p;
}
//#endif

/// The perturbed normal and its cosine with the ray (`Ray::normal`, Radiance's `raynormal`).
fn raynormal(r: Node) -> vec4f {
    let n0 = r.ron + r.pert;
    let l = length(n0);
    if (l == 0.0) { return vec4f(r.ron, r.rod); }
    var n = n0 / l;
    var nd = -dot(n, r.dir);
    if ((nd > 0.0) != (r.rod > 0.0)) { n += r.dir * (2.0 * nd); nd = -nd; }
    return vec4f(n, nd);
}

/// A node for a pattern evaluated off the ray tree (source potential, shadow chain).
fn pat_node(org: vec3f, dir: vec3f, rop: vec3f, ron: vec3f, rod: f32, rot: f32, dist_before: f32, sdb: f32, inst: u32) -> Node {
    var r: Node;
    r.org = org; r.dir = dir; r.rop = rop; r.ron = ron; r.rod = rod; r.rot = rot; r.dist_before = dist_before;
    r.sdb = sdb; r.pert = vec3f(0.0); r.smoothed = false; r.inst = inst; r.surf = NONE; r.kind = 0u; r.flat = false; r.weight = 1.0; r.rlvl = 0; r.crtype = SHADOW;
    r.rmax = 0.0; r.cext = vec3f(0.0); r.amb_depth = 0; r.cp = vec3f(1.0); r.dn = DN_NONE;
    return r;
}

// ---------------------------------------------------------------- sources
// source record (SRCW words): flags, obj, surf, mat, sloc(3), snorm(3), ss0(3), ss1(3), ss2v(3), ss2, srad, prox, transillum, weak, pad...
// 25 spot siz, 26..28 spot aim, 29 spot flen, 30..32 aim - C (spotout_distant's point)
const SRCW: u32 = 36u;
fn sflags(s: u32) -> u32 { return D[OFF_SRC + SRCW * s]; }
fn sb(s: u32) -> u32 { return OFF_SRC + SRCW * s; }

/// A distant spotlight source is outside its cone as seen from `org` (`spotout_distant`).
fn spotout_distant(b: u32, org: vec3f, dir: vec3f) -> bool {
    let vd = dv3(b + 30u) - org;
    let d = dot(dir, vd);
    return PI * (dot(vd, vd) - d * d) > df(b + 25u);
}

/// The spotlight cone test of `m_light`: direction `dir` (toward the source) is outside.
fn spot_out(siz: f32, aim: vec3f, dir: vec3f) -> bool { return siz < 2.0 * PI * (1.0 + dot(aim, dir)); }

/// A ray that escaped: which distant source does it hit (`Sources::sourcehit`)? NONE if none.
fn sourcehit(dir: vec3f, crtype: u32) -> u32 {
    var glowsrc = NONE;
    var transrc = NONE;
    for (var i = 0u; i < P.nsrc; i++) {
        work++;
        let b = sb(i);
        let f = D[b];
        if ((f & (SDISTANT | SVIRTUAL)) != SDISTANT) { continue; }
        if (2.0 * PI * (1.0 - dot(dv3(b + 4u), dir)) > df(b + 19u)) { continue; }
        if ((f & SSKIP) != 0u) { if (glowsrc == NONE) { glowsrc = i; } continue; }
        if (D[b + 22u] != 0u) { if (transrc == NONE) { transrc = i; } continue; }
        return i;
    }
    if (transrc != NONE && (crtype & (AMBIENT | SPECULAR)) != 0u) { return NONE; }
    return glowsrc;
}

// ---------------------------------------------------------------- the ray tree as a stack
// Item kinds
const IT_RAY: u32 = 0u;        // a ray to trace; `roul` set: roulette decided when popped
const IT_HEMI: u32 = 1u;       // an ambient hemisphere: generates its samples one by one
const IT_GAUSST: u32 = 2u;     // gaussamp's transmitted sample, drawn when popped
const IT_AGAUSST: u32 = 3u;    // agaussamp's transmitted sample (plastic2 family), drawn when popped
/// The pseudo-material of -I's irradiance surface (a `push_shade` part, `rayshade_mat`).
const MAT_IRR: u32 = 0xfffffffeu;
const IT_SHADE: u32 = 4u;      // a mixture's part: shade the node with a material (mixture.wgsl)

struct Item {
    kind: u32,
    rtype: u32,
    crtype: u32,
    rlvl: i32,
    org: vec3f,
    weight: f32,
    dir: vec3f,
    rmax: f32,
    cp: vec3f,          // product of coefficients from the primary ray
    dist_before: f32,
    cext: vec3f,
    amb_depth: i32,
    va: vec3f,          // HEMI: onrm; GAUSST: u
    roul: u32,
    vb: vec3f,          // HEMI: ux;   GAUSST: v
    n: u32,             // HEMI: samples per side
    vc: vec3f,          // HEMI: uy;   GAUSST: prdir
    k: u32,             // HEMI: next sample index + 1 (n*n+1 before setup)
    vd: vec3f,          // HEMI/GAUSST: acoef / coefficient colour of the children
    skip: u32,          // surface to ignore (planar self-intersection)
    skip_inst: u32,
    pw: f32,            // parent weight (for rayorigin of generated children)
    prot: f32,          // parent distance
    alpha2: f32,        // GAUSST
    clip: u32,          // antimatter clip set (antimatter.wgsl)
    cnt: u32,           // antimatter penetration counters
    dn: u32,            // distance node of the light (bits 0-7) and the node to open when traced (bits 8..; see `dn_open`)
}

const NSTACK: u32 = MAXSTACK;
// the ray-tree stack lives in a storage buffer (NSTACK entries per thread):
// huge private arrays make lavapipe's LLVM compile for many minutes
@group(0) @binding(5) var<storage, read_write> STK: array<Item>;
var<private> sbase: u32;
var<private> sp: u32;
var<private> acc: vec3f;
// Work split (P.split > 1 threads per primary ray, `tk` = this thread's share):
// every thread walks the primary ray's tree, but takes only the cells
// k = tk mod split of each first-level ambient hemisphere; what does not pass
// through such a cell is counted by share 0 only. `mute`: the item being
// processed is one whose light this thread does not count (Item.roul bit 1).
var<private> tk: u32;
var<private> mute: bool;

// The irradiance cache built in passes (amb_passes.rs): deferred ambient
// evaluations (queries) out, record sample rays in (mode 3).
struct Query {
    pos: vec3f, ray: u32,
    ron: vec3f, weight: f32,
    nrm: vec3f, rlvl: i32,
    coef: vec3f, crtype: u32,
    cext: vec3f, skip: u32,
    skip_inst: u32, q0: u32, q1: u32, q2: u32,
}
struct SampIn {
    cext: vec3f, weight: f32,
    rtype: u32, crtype: u32, rlvl: i32, level: i32,
    skip: u32, skip_inst: u32, s0: u32, s1: u32,
}
@group(0) @binding(8) var<storage, read_write> QOUT: array<Query>;
@group(0) @binding(9) var<storage, read> SAMP: array<SampIn>;
var<private> cur_ray: u32;

fn push(it: Item) {
    if (sp >= NSTACK) { set_fail(FAIL_STACK); return; }
    var c = it;
    if (mute) { c.roul |= 2u; } else { c.roul &= ~2u; }
    STK[sbase + sp] = c;
    sp++;
}

/// Light reaching the primary ray through `cp` (counted unless muted), shaded at a
/// node whose light counts for distance node `dn`.
fn gather(v: vec3f, dn: u32) {
    if (mute) { return; }
    acc += v;
    if (dtrack && dn < DMAX) { TS[cur_ray].dn[dn].y += bright(v); }
}

// ---------------------------------------------------------------- effective distance (`raydistance`)
// Radiance's effective length of a ray (ray.h `raydistance`: the mirrored length `rmt`
// where the mirrored light is more than half the ray's value, else the unmirrored `rxt`)
// extends the first hit through the specular children of glass, dielectric, mirror,
// pure-specular plastic/metal/trans and pass-through surfaces (m_glass.rs, m_normal.rs,
// ...). Record sample rays need it for the records' gradients and radii (amb_passes.rs,
// `hemi_add`), rtrace -ol and rpict -z for their output. The GPU keeps no ray tree, so
// the thread notes the nodes of that specular chain (at most DMAX, ThreadState.dn: x
// first-hit distance, y light gathered at the node, z the parent node | relation << 8)
// and `dn_distance` folds them when the ray is done. Light of a deeper node than the
// table holds counts for its parent; the light of deferred ambient queries (added on
// the host) does not count, and a mixture's two parts share their node.
const DMAX: u32 = 8u;
const DN_NONE: u32 = 0xFFu;
const REL_ROOT: u32 = 1u;         // the batch's ray
const REL_MIRROR_EXT: u32 = 2u;   // the mirrored child; rmt = rot + its distance
const REL_MIRROR: u32 = 3u;       // the mirrored child; rmt = rot
const REL_TRANS_EXT: u32 = 4u;    // a transmitted child; rxt = rot + its distance
const REL_PASS: u32 = 5u;         // the ray continued (raytrans, transparent trans): rmt, rxt extended, mcol passed
var<private> dtrack: bool;

/// The `dn` of a child of node `r` that opens a distance node of relation `rel`.
fn dn_child(r: Node, rel: u32) -> u32 { return (r.dn & 0xFFu) | (rel << 8u); }

/// When item `c` is traced (first hit at `t`, FHUGE for none): the distance node its
/// light counts for, opened if `c` asks for one (and the table has room).
fn dn_open(c: Item, t: f32) -> u32 {
    let parent = c.dn & 0xFFu;
    if (!dtrack || (c.dn >> 8u) == 0u) { return parent; }
    let k = TS[cur_ray].ndn;
    if (k >= DMAX) { return parent; }
    TS[cur_ray].ndn = k + 1u;
    TS[cur_ray].dn[k] = vec4f(t, 0.0, bitcast<f32>(c.dn), 0.0);
    return k;
}

/// The batch ray's effective distance from the noted nodes (children are noted after
/// their parents, so one backward sweep folds each subtree before its parent).
fn dn_distance(first: f32) -> f32 {
    let n = min(TS[cur_ray].ndn, DMAX);
    if (n == 0u) { return first; }
    var tot: array<f32, DMAX>;
    var mir: array<f32, DMAX>;
    var rmt: array<f32, DMAX>;
    var rxt: array<f32, DMAX>;
    var hasm: array<bool, DMAX>;
    for (var k = 0u; k < n; k++) {
        let d = TS[cur_ray].dn[k];
        tot[k] = d.y; mir[k] = 0.0; rmt[k] = FHUGE; rxt[k] = d.x; hasm[k] = false;
    }
    for (var k = n - 1u; k >= 1u; k--) {
        let code = bitcast<u32>(TS[cur_ray].dn[k].z);
        let p = code & 0xFFu;
        let rel = code >> 8u;
        let dist = select(rxt[k], rmt[k], mir[k] > 0.5 * tot[k]);
        if (p < k) {
            let rotp = TS[cur_ray].dn[p].x;
            tot[p] += tot[k];
            switch rel {
                case REL_MIRROR_EXT: { mir[p] = tot[k]; rmt[p] = rotp + dist; hasm[p] = true; }
                case REL_MIRROR: { mir[p] = tot[k]; rmt[p] = rotp; hasm[p] = true; }
                case REL_TRANS_EXT: { rxt[p] = rotp + dist; }
                case REL_PASS: {
                    rxt[p] = rotp + rxt[k];
                    if (!hasm[p]) { mir[p] = mir[k]; rmt[p] = rotp + rmt[k]; }
                }
                default: {}
            }
        }
    }
    return select(rxt[0], rmt[0], mir[0] > 0.5 * tot[0]);
}

/// The node being shaded (Radiance's RAY after intersection).
struct Node {
    org: vec3f,
    dir: vec3f,
    rop: vec3f,
    ron: vec3f,
    rod: f32,
    rot: f32,
    weight: f32,
    rlvl: i32,
    crtype: u32,
    rmax: f32,
    cext: vec3f,
    amb_depth: i32,
    dist_before: f32,
    sdb: f32,        // shadow_dist_before (Ray): distance along the shadow chain before this node
    pert: vec3f,     // normal perturbation (Ray::pert): a texfunc's, a smoothed mesh's; zero without
    smoothed: bool,  // the hit has a smoothed mesh normal (`smoothed` of the CPU's materials)
    cp: vec3f,       // multiplier of this node's value (coefficients x extinction)
    surf: u32,
    inst: u32,
    kind: u32,
    flat: bool,
    clip: u32,       // antimatter (antimatter.wgsl): the ray's clip set (Ray::clipset)
    newc: u32,       // the set for transmitted children (Ray::newcset)
    cnt: u32,        // penetration counters of the ray's transmitted ancestry
    amk: u32,        // counter mask of the hit's modifier
    dn: u32,         // the distance node this node's light counts for (`dn_open`; DN_NONE: none)
}

fn ext1(x: f32) -> f32 { if (x <= FTINY) { return 1.0; } if (x > 92.0) { return 0.0; } return exp(-x); }

/// Child ray weight and level checks (`Ray::child`, the deterministic part).
/// Returns the item with weight set; kind IT_RAY; `weight <= 0` means no child.
fn rayorigin(r: Node, rt: u32, rc: vec3f, has_rc: bool) -> Item {
    var c: Item;
    c.kind = IT_RAY;
    c.rtype = rt;
    c.crtype = r.crtype | rt;
    c.rlvl = r.rlvl;
    c.org = r.rop;
    c.cext = r.cext;
    c.amb_depth = r.amb_depth;
    c.dist_before = r.dist_before + r.rot;
    c.dn = r.dn & 0xFFu;
    c.skip = select(NONE, r.surf, r.flat || r.kind == K_MESHTRI);
    c.skip_inst = r.inst;
    var rw = 1.0;
    c.cp = r.cp;
    if (has_rc) { rw = min(intens(rc), 1.0); c.cp = r.cp * rc; }
    c.weight = r.weight * rw;
    if ((rt & RAYREFL) != 0u) {
        c.rlvl = r.rlvl + 1;
        c.rmax = 0.0;
    } else {
        c.rmax = select(0.0, r.rmax - r.rot, r.rmax > FTINY);
    }
    let re = min(r.cext.x, min(r.cext.y, r.cext.z)) * r.rot;
    if (re > 0.1) { if (re > 92.0) { c.weight = 0.0; } else { c.weight *= exp(-re); } }
    c.roul = 0u;
    am_carry(&c, r, rt);
    if (r.rot >= FHUGE * 0.99) { c.weight = 0.0; }
    if (c.weight <= 0.0) { return c; }
    if ((c.crtype & SHADOW) != 0u) { return c; }
    if (P.lr <= 0 && has_rc) {
        if (P.lr < 0 && c.rlvl > -P.lr) { c.weight = 0.0; return c; }
        c.roul = 1u;   // decided when the child is traced
        return c;
    }
    if (!(c.weight >= P.lw && c.rlvl <= abs(P.lr))) { c.weight = 0.0; }
    return c;
}

/// The random part of `Ray::child`: Russian roulette below `-lw`.
fn roulette(c: ptr<function, Item>) -> bool {
    if (((*c).roul & 1u) == 0u) { return true; }
    (*c).roul &= ~1u;
    if ((*c).weight >= P.lw) { return true; }
    if (rand() > (*c).weight / P.lw) { return false; }
    (*c).cp *= P.lw / (*c).weight;
    (*c).weight = P.lw;
    return true;
}

/// A child that continues the ray unchanged (`raytrans`).
fn raytrans(r: Node) {
    var c = rayorigin(r, TRANS, vec3f(1.0), false);
    if (c.weight <= 0.0) { return; }
    c.dir = r.dir;
    c.dn = dn_child(r, REL_PASS);
    push(c);
}

/// A unit vector perpendicular to `v`, randomly oriented (`perpendicular`).
fn perpendicular(v: vec3f) -> vec3f {
    var v1 = vec3f(0.5 - rand(), 0.5 - rand(), 0.5 - rand());
    let o = below(6u);
    var ord: vec3u;
    switch o { case 0u: { ord = vec3u(0u, 1u, 2u); } case 1u: { ord = vec3u(0u, 2u, 1u); } case 2u: { ord = vec3u(1u, 0u, 2u); }
        case 3u: { ord = vec3u(1u, 2u, 0u); } case 4u: { ord = vec3u(2u, 0u, 1u); } default: { ord = vec3u(2u, 1u, 0u); } }
    for (var i = 2; i >= 0; i--) {
        work++;
        let a = ord[i];
        if (v[a] > -0.6 && v[a] < 0.6) {
            v1[a] = 1.0;
            let p = cross(v1, v);
            let l = length(p);
            if (l > 0.0) { return p / l; }
            break;
        }
    }
    // any orthonormal vector (glam's construction)
    let sg = select(-1.0, 1.0, v.z >= 0.0);
    let a = -1.0 / (sg + v.z);
    let bb = v.x * v.y * a;
    return vec3f(1.0 + sg * v.x * v.x * a, sg * bb, -sg * v.x);
}

// -------- direct lighting (source.rs `direct`)
struct NormDat {
    mcolor: vec3f,
    scolor: vec3f,
    specfl: u32,
    alpha2: f32,
    rdiff: f32,
    rspec: f32,
    trans: f32,
    tdiff: f32,
    tspec: f32,
    pnorm: vec3f,
    pdot: f32,
    prdir: vec3f,
    rdir: vec3f,
    kind: u32,      // direct-light coefficient (`dircoef`): 0 dirnorm, 1 dirashik, 2 diraniso, ND_NONE none
    u: vec3f,       // ashik2/aniso: orientation frame
    v: vec3f,
    ua: f32,        // aniso: roughness along u, across; ashik2: the exponents
    va: f32,
}

const ND_NONE: u32 = 0xffu;

/// The material's direct-light coefficient (the CPU passes a closure to `direct`).
fn dircoef(np: NormDat, ldir: vec3f, omega: f32) -> vec3f {
//#if ASHIK
    if (np.kind == 1u) { return dirashik(np, ldir, omega); }
//#endif
//#if ANISO
    if (np.kind == 2u) { return diraniso(np, ldir, omega); }
//#endif
//#if BRDF
    if (np.kind == 3u) { return dirbrdf(np, ldir, omega); }
//#endif
    return dirnorm(np, ldir, omega);
}

fn fresne(ci: f32) -> f32 { return exp(-5.85 * ci) - 0.00287989916; }

/// Direct-light coefficient (`dirnorm`).
fn dirnorm(np: NormDat, ldir: vec3f, omega: f32) -> vec3f {
    var cval = vec3f(0.0);
    let ldot = dot(np.pnorm, ldir);
    if (ldot < 0.0) { if (np.trans <= FTINY) { return cval; } } else { if (np.trans >= 1.0 - FTINY) { return cval; } }
    var lrdiff = np.rdiff;
    var ltdiff = np.tdiff;
    if ((np.specfl & SP_PURE) != 0u && np.rspec >= FRESTHRESH && (lrdiff > FTINY || ltdiff > FTINY)) {
        let d = 1.0 - fresne(abs(ldot));
        lrdiff *= d; ltdiff *= d;
    }
    if (ldot > FTINY && lrdiff > FTINY) { cval += np.mcolor * (ldot * omega * lrdiff / PI); }
    if (ldot < -FTINY && ltdiff > FTINY) { cval += np.mcolor * (-ldot * omega * ltdiff / PI); }
    if (ldot > FTINY && (np.specfl & (SP_REFL | SP_PURE)) == SP_REFL) {
        var dtmp = np.alpha2;
        if ((np.specfl & SP_FLAT) != 0u) { dtmp += (1.0 - P.dj) * omega * (0.25 / PI); }
        let v = ldir - np.rdir;
        var d2 = dot(v, np.pnorm);
        d2 *= d2;
        let d3 = dot(v, v);
        let d4 = (d3 - d2) / d2;
        let d = exp(-d4 / dtmp) * d3 / (PI * d2 * d2 * dtmp);
        if (d > FTINY) { cval += np.scolor * (d * ldot * omega); }
    }
    if (ldot < -FTINY && (np.specfl & (SP_TRAN | SP_PURE)) == SP_TRAN) {
        let dtmp = np.alpha2 + omega / PI;
        let d = exp((2.0 * dot(np.prdir, ldir) - 2.0) / dtmp) / (PI * dtmp);
        if (d > FTINY) { cval += np.mcolor * (d * np.tspec * omega * sqrt(-ldot / np.pdot)); }
    }
    return cval;
}

/// Potential of source `sn` in direction `dir` from `org` (`srcvalue`): the
/// emitted radiance, or zero if the source's own surface is not hit.
/// `db`: the shadow ray's dist_before (the shaded node's dist_before + rot).
fn srcvalue(sn0: u32, org0: vec3f, dir0: vec3f, db0: f32) -> vec3f {
    var sn = sn0; var org = org0; var dir = dir0; var db = db0;
    var vc = vec3f(1.0);
//#if VIRTUAL
    // a virtual source: its mirrors first (m_mirror.wgsl), then the source it relays
    if ((sflags(sn) & SVIRTUAL) != 0u) {
        var st = array<vec4f, 2>(vec4f(org, db), vec4f(dir, 0.0));
        if (!virtual_chain(&st, &sn, &vc)) { return vec3f(0.0); }
        org = st[0].xyz; db = st[0].w; dir = st[1].xyz;
    }
//#endif
    let b = sb(sn);
    let f = D[b];
    let mi = D[b + 3u];
    // the shadow ray as the CPU shades it: a distant source keeps rayclear's
    // fields (rop = org, ron = -dir, rod = 1, rot = FHUGE), a local one its hit
    var sr = pat_node(org, dir, org, -dir, 1.0, FHUGE, db, 0.0, NONE);
    if ((f & SDISTANT) != 0u) {
        if (2.0 * PI * (1.0 - dot(dv3(b + 4u), dir)) > df(b + 19u)) { return vec3f(0.0); }
    } else {
        let h = hit_prim(D[b + 2u], org, dir, FHUGE, P.eps);
        if (!h.ok) { return vec3f(0.0); }
        if (-dot(dir, h.n) < 0.0) { return vec3f(0.0); }   // back of the emitter
        sr.rop = org + dir * h.t; sr.ron = h.n; sr.rod = -dot(dir, h.n); sr.rot = h.t;
    }
    // m_light on the source: a spotlight material's cone
    if (mtype(mi) == M_LIGHT && D[OFF_MAT + 16u * mi + 2u] == 1u && spot_out(mp(mi, 0u), dv3(OFF_MAT + 16u * mi + 8u), dir)) { return vec3f(0.0); }
//#if CALPAT_SRC
    return vc * mcol(mi) * raytexture(mi, sr).pc;
//#endif
    return vc * mcol(mi);
}

/// Transmission along a shadow ray toward source `sn` (the shadow branch of
/// `raycont` through trans, glass, dielectric, void and illum); zero if blocked.
/// `db`: the shadow ray's dist_before (for the T and Ts channels of patterns).
/// `crt`: the shaded node's crtype; `clip0`, `cnt0`: the shadow ray's antimatter clip set
/// and counters (antimatter.wgsl). A virtual source (SVIRTUAL) is followed through its
/// mirrors: aimed at one, the ray is reflected toward the source it relays (m_mirror.wgsl).
fn shadow_trans(sn: u32, org0: vec3f, dir0: vec3f, skip0: u32, skip_inst0: u32, db: f32, crt: u32, clip0: u32, cnt0: u32, cext0: vec3f) -> vec3f {
    var b = sb(sn);
    var sobj = D[b + 1u];
    var distant = (D[b] & SDISTANT) != 0u;
    var clip = clip0; var cnt = cnt0;
    var org = org0; var dir = dir0; var skip = skip0; var skip_inst = skip_inst0;
    var tr = vec3f(1.0);
    var bent = false;
    // the extinction of the medium the shadow ray starts in (rayorigin copies the
    // parent's: a surface under water sees its sources through the water)
    var cext = cext0;
    var sd = 0.0;   // shadow distance before this segment
    for (var it = 0; it < 32; it++) {
        work++;
        let h = world_intersect(org, dir, FHUGE, skip, skip_inst);
        if (h.surf == NONE) {
            // a ray aimed at a virtual source that meets nothing at all is not blocked
            // (source.rs `direct`: no hit, no raycont); a later segment that escapes is
            // (sourcehit skips virtual sources)
            if ((D[b] & SVIRTUAL) != 0u) { return select(vec3f(0.0), tr, it == 0); }
            if (!distant) { return vec3f(0.0); }
            if (bent && 2.0 * PI * (1.0 - dot(dv3(b + 4u), dir)) > df(b + 19u)) { return vec3f(0.0); }
            if (max(cext.x, max(cext.y, cext.z)) > 0.0) { return vec3f(0.0); }
            return tr;
        }
        let e = cext * h.t;
        let tr_in = tr;   // before this segment's extinction (a dielectric may set its own)
        tr *= vec3f(ext1(e.x), ext1(e.y), ext1(e.z));
        if ((D[b] & SVIRTUAL) == 0u && D[OFF_SURF + 4u * h.surf + 2u] == sobj && h.inst == NONE) { return tr; }
        let p = org + dir * h.t;
        var mi = mat_of(h.modifier);
//#if TEXT
        // mixtext: the part chosen by the text at the hit (void: the shadow ray goes on)
        if (mtype(mi) == M_MIXTEXT) { mi = mixtext_part(mi, p, h.inst); }
//#endif
        var ron = h.normal; var rod = h.rod;
        let planar = h.kind == K_POLY || h.kind == K_RING || h.kind == K_MESHTRI;
        // this segment's hit as the CPU's shadow child sees it (before any flip)
        var hn = pat_node(org, dir, p, h.normal, h.rod, h.t, db + sd, sd, h.inst);
        sd += h.t;
        let amk = am_mask(h.modifier);
        var nclip = clip;
//#if AMAT
        // antimatter: a clipped surface is passed; an antimatter surface passes the ray
        // (its list added to or removed from the set) or, left from inside a clipped
        // object, is shaded flipped with its first modifier (m_clip)
        if ((clip & am_bit(h.modifier)) != 0u) {
            cnt = am_count(cnt, amk, rod > 0.0);
            org = p; skip = select(NONE, h.surf, planar); skip_inst = h.inst;
            continue;
        }
        if (mtype(mi) == M_ANTI) {
            let rec = OFF_MAT + 16u * mi;
            nclip = select(clip & ~D[rec + 8u], clip | D[rec + 8u], rod > 0.0);
            let k = D[rec + 9u];
            if (k != NONE && am_inside(cnt, k)) {
                ron = -ron; rod = -rod; hn.ron = -hn.ron; hn.rod = -hn.rod;
                mi = D[rec + 12u];
            } else {
                clip = nclip; cnt = am_count(cnt, amk, rod > 0.0);
                org = p; skip = select(NONE, h.surf, planar); skip_inst = h.inst;
                continue;
            }
        }
//#endif
//#if MIRROR
        if (mtype(mi) == M_MIRROR) {
            if ((D[b] & SVIRTUAL) != 0u && D[OFF_SURF + 4u * h.surf + 2u] == sobj && h.inst == NONE) {
                // the mirror this virtual source is seen in: back black (passed with -bv-)
                if (rod < 0.0) {
                    if ((P.flags & 2u) != 0u) { return vec3f(0.0); }
                    clip = nclip; cnt = am_count(cnt, amk, false);
                    org = p; skip = select(NONE, h.surf, planar); skip_inst = h.inst;
                    continue;
                }
                // reflected (a reflection: clip set and counters kept) toward the source it
                // relays; its colour is in the potential already (srcvalue)
                dir = normalize(dir + ron * (2.0 * rod));
                org = p; skip = select(NONE, h.surf, planar); skip_inst = h.inst;
                b = sb(D[b + 33u]); sobj = D[b + 1u]; distant = (D[b] & SDISTANT) != 0u;
                bent = true;
                continue;
            }
            // not aimed at it: the alternate material where it is safe, else blocked
            let fl = D[OFF_MAT + 16u * mi + 2u];
            let pass_ok = rod < 0.0 || (crt & (AMBIENT | SPECULAR)) == 0u;
            if ((fl & 1u) != 0u && pass_ok) {
                clip = nclip; cnt = am_count(cnt, amk, rod > 0.0);
                org = p; skip = select(NONE, h.surf, planar); skip_inst = h.inst;
                continue;
            }
            if ((fl & 2u) != 0u && (pass_ok || (fl & 4u) != 0u)) { mi = D[OFF_MAT + 16u * mi + 12u]; } else { return vec3f(0.0); }
        }
//#endif
        let mt = mtype(mi);
//#if AMAT
        // every branch below blocks or transmits (TRANS child): its side as the material
        // sees it (plastic and glass flip a back hit with -bv+)
        clip = nclip;
        cnt = am_count(cnt, amk, rod > 0.0 || ((mt == M_NORMAL || mt == M_GLASS) && rod < 0.0 && (P.flags & 2u) != 0u));
//#endif
        // the pattern of a material that may transmit (one call site: see raytexture);
        // evaluated even where the CPU returns before raytexture (no side effects)
        var pcs = vec3f(1.0);
        var perts = vec3f(0.0);
//#if CALPAT_SHADOW
        // only where the CPU's material reaches raytexture for a shadow ray (a pattern
        // recursing too deep fails the ray, FAIL_RECURSION, so it must not run elsewhere)
        var tex_used = mt == M_DIELECTRIC;
        if (mt == M_NORMAL) { tex_used = (D[OFF_MAT + 16u * mi + 2u] & 2u) != 0u && (rod >= 0.0 || (P.flags & 2u) != 0u); }
        if (mt == M_GLASS) { tex_used = (rod > 0.0 || (P.flags & 2u) != 0u) && intens(mcol(mi)) > 1e-15; }
        if (tex_used) { let tx = raytexture(mi, hn); pcs = tx.pc; perts = tx.pert; }
//#endif
        perts += smooth_pert(h);
        if (mt == M_VOID) {
        } else if (mt == M_NORMAL) {
            let mf = D[OFF_MAT + 16u * mi + 2u];
            if ((mf & 2u) == 0u) { return vec3f(0.0); }
            if (rod < 0.0) { if ((P.flags & 2u) == 0u) { skip = select(NONE, h.surf, planar); skip_inst = h.inst; org = p; continue; } ron = -ron; rod = -rod; }
            // shade_normal, shadow branch: pure specular transmission only
            let alpha2 = mp(mi, 1u) * mp(mi, 1u);
            if (alpha2 > FTINY) { return vec3f(0.0); }
            var rspec = mp(mi, 0u);
            let pdot = max(rod, 0.001);
            if (rspec >= FRESTHRESH) { rspec += fresne(pdot) * (1.0 - rspec); }
            let trans = mp(mi, 2u) * (1.0 - rspec);
            let tspec = trans * mp(mi, 3u);
            if (tspec <= FTINY) { return vec3f(0.0); }
            tr *= mcol(mi) * pcs * tspec;
        } else if (mt == M_GLASS) {
            if ((P.flags & 2u) == 0u && rod <= 0.0) { skip = select(NONE, h.surf, planar); skip_inst = h.inst; org = p; continue; }
            var mc = mcol(mi);
            if (intens(mc) <= 1e-15) { return vec3f(0.0); }
            mc = max(mc, vec3f(1e-15));
            // the perturbed normal's cosine with a texfunc (m_glass.rs)
            var hf = hn;
            hf.pert = perts;
            if (rod < 0.0) { rod = -rod; hf.ron = -hf.ron; hf.rod = -hf.rod; hf.pert = -perts; }
            if (dot(perts, perts) > FTINY * FTINY) { rod = raynormal(hf).w; }
            let rindex = mp(mi, 0u);
            let n2 = rindex * rindex;
            let cos2 = sqrt((1.0 - 1.0 / n2) + rod * rod / n2);
            mc = pow(mc, vec3f(1.0 / cos2));
            let r1e = pow((rod - rindex * cos2) / (rod + rindex * cos2), 2.0);
            let r1m = pow((1.0 / rod - rindex / cos2) / (1.0 / rod + rindex / cos2), 2.0);
            let tc = 0.5 * (1.0 - r1e) * (1.0 - r1e) * mc / (1.0 - r1e * r1e * mc * mc)
                + 0.5 * (1.0 - r1m) * (1.0 - r1m) * mc / (1.0 - r1m * r1m * mc * mc);
            tr *= tc * pcs;
        } else if (mt == M_DIELECTRIC) {
            // refracted shadow ray, absorbed inside
            var cos1 = rod;
            var dnorm = ron;
            var nratio = mp(mi, 0u);
            let pcd = pcs;
            // interface: the medium on the normal's side has colour 2 and index 2
            let iface = (D[OFF_MAT + 16u * mi + 2u] & 1u) != 0u;
            if (iface) { nratio /= mp(mi, 1u); }
            // the extinction over the segment that arrived here is the one m_dielectric
            // sets on the ray (leaving: colour 1; an interface entered: colour 2), else
            // the inherited one (rayparticipate runs after shading)
            if (cos1 < 0.0) {
                cos1 = -cos1; dnorm = -dnorm;
                let ea = extinction(mcol(mi), pcd) * h.t;
                tr = tr_in * vec3f(ext1(ea.x), ext1(ea.y), ext1(ea.z));
                cext = select(vec3f(0.0), extinction(dv3(OFF_MAT + 16u * mi + 9u), pcd), iface);
            } else {
                nratio = 1.0 / nratio;
                if (iface) {
                    let ea = extinction(dv3(OFF_MAT + 16u * mi + 9u), pcd) * h.t;
                    tr = tr_in * vec3f(ext1(ea.x), ext1(ea.y), ext1(ea.z));
                }
                cext = extinction(mcol(mi), pcd);
            }
            let d2 = 1.0 - nratio * nratio * (1.0 - cos1 * cos1);
            if (d2 < FTINY) { return vec3f(0.0); }
            let cos2 = sqrt(d2);
            let a = (cos1 - nratio * cos2) / (cos1 + nratio * cos2);
            let bq = (1.0 / cos1 - nratio / cos2) / (1.0 / cos1 + nratio / cos2);
            let refl = 0.5 * (a * a + bq * bq);
            tr *= (1.0 - refl) * nratio * nratio;
            dir = normalize(dir * nratio + dnorm * (nratio * cos1 - cos2));
            bent = true;
        } else if (mt == M_ILLUM) {
            let illumblock = rod > 0.0 && D[b + 23u] != 0u;
            if (illumblock) { return vec3f(0.0); }
        } else {
            return vec3f(0.0);   // another emitter, or opaque
        }
        if (cmean(tr) <= 0.0) { return vec3f(0.0); }
        org = p;
        skip = select(NONE, h.surf, planar);
        skip_inst = h.inst;
    }
    set_fail(FAIL_SHADOW);
    return vec3f(0.0);
}

fn dist2(a: vec3f, b: vec3f) -> f32 { let d = a - b; return dot(d, d); }

/// Sample direction and solid angle on a partition of source `sn` (`sample_dir`).
/// Returns (dir, dom) with dom <= 0 for a rejected sample; `dist` gets the distance.
fn sample_dir(sn: u32, ct: vec3i, sz: vec3i, org: vec3f, nparts: u32, dist: ptr<function, f32>) -> vec4f {
    let b = sb(sn);
    let f = D[b];
    var vpos = vec3f(0.0);
    if (P.dj > FTINY) {
        let nn = select(3, 2, (f & SFLAT) != 0u);
        for (var i = 0; i < nn; i++) { work++; vpos[i] = P.dj * (1.0 - 2.0 * rand()) * f32(sz[i]) / f32(MAXSPART); }
    }
    vpos += vec3f(ct) / f32(MAXSPART);
    if ((f & SCIR) != 0u && (nparts > 1u || P.dj > 0.7)) {
        var trim: vec3f;
        if ((f & (SFLAT | SDISTANT)) != 0u) {
            let d = 1.12837917;
            trim = vec3f(d * sqrt(1.0 - 0.5 * vpos.y * vpos.y), d * sqrt(1.0 - 0.5 * vpos.x * vpos.x), 0.0);
        } else {
            let q = vpos * vpos;
            let mx = max(q.x, max(q.y, q.z));
            let sum = q.x + q.y + q.z;
            let tv = select(0.0, (1.0 / 0.7236) * sqrt(mx / sum), sum > FTINY * FTINY);
            trim = vec3f(tv);
        }
        vpos *= trim;
    }
    var dir = dv3(b + 4u) + dv3(b + 10u) * vpos.x + dv3(b + 13u) * vpos.y + dv3(b + 16u) * vpos.z;
    if ((f & SDISTANT) == 0u) { dir -= org; }
    let d = length(dir);
    if (d == 0.0) { return vec4f(0.0); }
    dir /= d;
    var dom: f32;
    if ((f & SFLAT) != 0u) {
        dom = -dot(dv3(b + 7u), dir) * f32(sz.x * sz.y) / f32(MAXSPART * MAXSPART);
    } else {
        dom = f32(sz.x * sz.y) * f32(sz.z) / (64.0 * 64.0 * 64.0);
    }
    if ((f & SDISTANT) != 0u) {
        *dist = FHUGE;
        return vec4f(dir, dom * df(b + 19u));
    }
    if (dom <= 1e-4) { return vec4f(0.0); }
    *dist = d;
    return vec4f(dir, dom * df(b + 19u) / (d * d));
}

// -------- direct light with adaptive shadow testing (source.rs `direct_in`)
// With -dt > 0 Radiance sorts a point's source samples by their unshadowed
// contribution, tests shadows in that order until what is left (the next ncnts^dc
// samples) falls below -dt / weight of the ray's value so far, and adds the untested
// rest weighted by the run's hit rate of their sources (per-source counts, SSTAT),
// scaled by how this point's tested samples fared against theirs. The kernel keeps
// the NCAND brightest samples (insertion-sorted as they are met); the rest are met
// again by a second walk over the sources from the same random state (phases 2 and
// 3): with more than NCAND samples, ones below the kept are all tested once the kept
// are spent (Radiance may skip some of them), and a look-ahead window reaching past
// the kept counts them at their mean brightness. The run's counts are a snapshot per
// dispatch (SSNAP, the host copies SSTAT before each), so results do not depend on
// thread timing; a replay (P.flags bit 4) adds nothing to them, as the CPU twin's
// replays learn nothing.
const NCAND: u32 = 16u;
const MINSHADCNT: u32 = 2u;
var<private> cd_dir: array<vec4f, NCAND>;   // direction, brightness
var<private> cd_val: array<vec3f, NCAND>;   // contribution (source value x coefficient)
var<private> cd_src: array<vec3f, NCAND>;   // source value
var<private> cd_id: array<vec2u, NCAND>;    // source, walk index
var<private> cd_n: u32;         // samples kept
var<private> cd_all: u32;       // samples met (phase 1), or walk index (phases 2, 3)
var<private> cd_rest: f32;      // brightness of the samples not kept
var<private> cd_phase: u32;     // 0 test at once (-dt 0), 1 keep, 2 test the ones not kept, 3 add them at cd_prob
var<private> cd_hits: u32;      // tested samples that reached their source
var<private> cd_hwt: f32;       // sum of their sources' hit rates
var<private> cd_prob: f32;      // phase 3: cd_hits / cd_hwt
var<private> cd_rc: vec3f;      // the light the shaded node has so far (Radiance's r->rcol at direct())
var<private> cd_rest_young: bool;  // a sample not kept is of a source without MATURE tests yet
var<private> node_rc: vec3f;    // its ambient, where known when `direct` runs (`multambient`)
@group(0) @binding(10) var<storage, read_write> SSTAT: array<atomic<u32>>;   // per source: hits, tests (run)
@group(0) @binding(11) var<storage, read> SSNAP: array<u32>;                 // the same at this dispatch's start
@group(0) @binding(12) var<storage, read> RVAL: array<vec4f>;                // replay: per ray (offset, count), then values

/// A source's hit rate over the run so far (the dispatch's snapshot). Radiance counts a
/// test before it weighs the source, which matters only while its counts are small; the
/// kernel leaves the point's own tests out, so that where every source has the same rate
/// (a fresh run's (1, 2) say) the untested samples count at the point's own hit fraction,
/// not at a rate its own tests raised for the tested ones (cornell_box, -ab 0 -dt .5,
/// one dispatch: 8% low with them counted).
fn src_rate(sn: u32) -> f32 {
    return f32(SSNAP[2u * sn]) / max(f32(SSNAP[2u * sn + 1u]), 1.0);
}

/// Tests of a source in the snapshot before its rate weighs untested samples: until then
/// its samples are all tested. Radiance weighs them from its first rays on, but its early
/// rays are few, and a GPU's first dispatch is all of a run's first rays at once (on a
/// card, one dispatch is often the run: mc_office_classic, -ab 3 -aa 0 at the default -dt,
/// with every rate at the fresh run's 0.5 failed the comparison with the CPU).
const MATURE: u32 = 128u;
fn mature(sn: u32) -> bool { return SSNAP[2u * sn + 1u] >= MATURE; }

/// True if every sample from sorted position `i` on is of a mature source.
fn all_mature(i: u32) -> bool {
    if (cd_rest_young) { return false; }
    for (var j = i; j < cd_n; j++) { if (!mature(cd_id[j].x)) { return false; } }
    return true;
}

/// Shadow test of one sample: (light arriving, 1) or (0, 0) when blocked; counted in
/// the run's statistics (not by a replay, nor at -dt 0, where they are not used).
fn test_sample(r: Node, sn: u32, dir: vec3f, val: vec3f, srccol: vec3f) -> vec4f {
    let db = r.dist_before + r.rot;
    let skip = select(NONE, r.surf, r.flat || r.kind == K_MESHTRI);
    // the shadow ray's clip set and counters (a TSHADOW ray, through the surface, is
    // a transmitted child; the shading material has turned the surface to face it)
    var sclip = r.clip; var scnt = r.cnt;
//#if AMAT
    if ((r.rod > 0.0) != (dot(r.ron, dir) > 0.0)) { sclip = r.newc; scnt = am_count(r.cnt, r.amk, true); }
//#endif
    let tr = shadow_trans(sn, r.rop, dir, skip, r.inst, db, r.crtype, sclip, scnt, r.cext);
    let hit = cmean(srccol * tr) > FTINY;
    if (cd_phase != 0u && (P.flags & 16u) == 0u && SSNAP[2u * sn + 1u] < 0x40000000u) {
        atomicAdd(&SSTAT[2u * sn + 1u], 1u);
        if (hit) { atomicAdd(&SSTAT[2u * sn], 1u); }
    }
    if (!hit) { return vec4f(0.0); }
    return vec4f(val * tr, 1.0);
}

/// Light `v` from a source sample into the shaded node (`acc` and the node's own sum).
fn add_direct(r: Node, v: vec3f) {
    cd_rc += v;
    gather(r.cp * v, r.dn);
}

/// True if walk index `k` is one of the kept samples.
fn kept(k: u32) -> bool {
    for (var j = 0u; j < cd_n; j++) { if (cd_id[j].y == k) { return true; } }
    return false;
}

/// One source sample: potential and coefficient, then by `cd_phase` tested at once,
/// kept for the sorted tests, or (not kept) tested or added at the estimated rate.
fn direct_sample(r: Node, np: NormDat, sn: u32, ct: vec3i, sz: vec3i, nparts: u32) {
    let b = sb(sn);
    let f = D[b];
    var d = 0.0;
    let s = sample_dir(sn, ct, sz, r.rop, nparts, &d);
    if (s.w == 0.0) { return; }
    let dir = s.xyz;
    var dom = s.w;
    if ((f & SDISTANT) != 0u) {
        if ((f & SSPOT) != 0u && spotout_distant(b, r.rop, dir)) { return; }
    } else {
        if ((f & SPROX) != 0u && d > df(b + 21u)) { return; }
        if ((f & SSPOT) != 0u) {
            if (spot_out(df(b + 25u), dv3(b + 26u), dir)) { return; }
            dom *= d * d;
            let dd = d + df(b + 29u);
            dom /= dd * dd;
        }
    }
    let coef = dircoef(np, dir, dom);
    if (intens(coef) <= 0.0) { return; }
    let db = r.dist_before + r.rot;
    var srccol = srcvalue(sn, r.rop, dir, db);
    // the potential's own extinction (srcvalue's rayparticipate with the shaded ray's
    // medium): a distant source is at FHUGE, so none is seen from inside an absorbing
    // dielectric (a local one is attenuated by shadow_trans's first segment, the same)
    if ((f & (SDISTANT | SVIRTUAL)) == SDISTANT && intens(r.cext) > 1.0 / FHUGE) {
        let e = r.cext * FHUGE;
        srccol *= vec3f(ext1(e.x), ext1(e.y), ext1(e.z));
    }
    let val = srccol * coef;
    let brt = bright(val);
    if (brt <= 0.0) { return; }
    if (cd_phase == 0u) {
        let t = test_sample(r, sn, dir, val, srccol);
        if (t.w > 0.0) { add_direct(r, t.xyz); }
        return;
    }
    let k = cd_all;
    cd_all++;
    if (cd_phase == 1u) {
        // insertion after every kept sample at least as bright (a stable descending sort)
        var at = cd_n;
        while (at > 0u && cd_dir[at - 1u].w < brt) { at--; }
        if (at >= NCAND) { cd_rest += brt; cd_rest_young = cd_rest_young || !mature(sn); return; }
        if (cd_n == NCAND) {
            cd_rest += cd_dir[NCAND - 1u].w;
            cd_rest_young = cd_rest_young || !mature(cd_id[NCAND - 1u].x);
        } else { cd_n++; }
        var j = cd_n - 1u;
        while (j > at) { cd_dir[j] = cd_dir[j - 1u]; cd_val[j] = cd_val[j - 1u]; cd_src[j] = cd_src[j - 1u]; cd_id[j] = cd_id[j - 1u]; j--; }
        cd_dir[at] = vec4f(dir, brt);
        cd_val[at] = val;
        cd_src[at] = srccol;
        cd_id[at] = vec2u(sn, k);
        return;
    }
    if (kept(k)) { return; }
    if (cd_phase == 2u) {
        let t = test_sample(r, sn, dir, val, srccol);
        if (t.w > 0.0) { add_direct(r, t.xyz); cd_hits++; }
        cd_hwt += src_rate(sn);
    } else {
        let prob = cd_prob * src_rate(sn);
        add_direct(r, select(val, val * prob, prob < 1.0));
    }
}

/// Brightness of the sorted samples from position `i` on (`ncnts` in all; past the
/// kept ones at the mean of the rest).
fn cd_tail(i: u32, ncnts: u32) -> f32 {
    if (i >= ncnts) { return 0.0; }
    if (i >= cd_n) { return cd_rest * f32(ncnts - i) / f32(ncnts - cd_n); }
    var t = cd_rest;
    for (var j = i; j < cd_n; j++) { t += cd_dir[j].w; }
    return t;
}

/// Every source's samples (`direct`'s walk), handed to `direct_sample`.
fn direct_walk(r: Node, np: NormDat) {
    for (var sn = 0u; sn < P.nsrc; sn++) {
        work++;
        let b = sb(sn);
        let f = D[b];
        // srcskip
        if ((f & SSKIP) != 0u) { continue; }
        if ((f & (SPROX | SDISTANT)) == SPROX) {
            let pr = df(b + 21u) + df(b + 20u);
            if (dist2(r.rop, dv3(b + 4u)) > pr * pr) { continue; }
        }
        let whole_ct = vec3i(0); let whole_sz = vec3i(MAXSPART);
        // flat sources with -ds: flt_partit, iteratively; others one whole partition
        // (a leaf at once: mp < 2), so `direct_sample` has one call site
        let split = !(P.ds <= FTINY || (f & SFLAT) == 0u || (f & SDISTANT) != 0u);
        if (split && dot(r.rop - dv3(b + 4u), dv3(b + 7u)) <= 0.0) { continue; }
        var dv2 = 2.0 * r.weight / P.ds;
        dv2 *= dv2;
        let ss0 = dv3(b + 10u); let ss1 = dv3(b + 13u);
        let du2_0 = dv2 * dot(ss0, ss0);
        let dv2_0 = dv2 * dot(ss1, ss1);
        var nparts = 0u;
        for (var ipass = 0; ipass < 2; ipass++) {
            work++;
            // stack of (cent, u, v, du2, dv2, mp, ct, sz)
            var s_cent: array<vec3f, 8>; var s_u: array<vec3f, 8>; var s_v: array<vec3f, 8>;
            var s_d: array<vec3f, 8>;  // du2, dv2, mp
            var s_ct: array<vec3i, 8>; var s_sz: array<vec3i, 8>;
            var top = 1;
            s_cent[0] = dv3(b + 4u); s_u[0] = ss0; s_v[0] = ss1; s_d[0] = vec3f(du2_0, dv2_0, select(1.0, f32(MAXSPART), split));
            s_ct[0] = whole_ct; s_sz[0] = whole_sz;
            while (top > 0) {
                work++;
                top--;
                let cent = s_cent[top]; let u = s_u[top]; let v = s_v[top]; let dd = s_d[top];
                let ct = s_ct[top]; let sz = s_sz[top];
                let d2 = dist2(r.rop, cent);
                if (dd.z < 2.0 || (d2 >= dd.x && d2 >= dd.y)) {
                    if (ipass == 0) { nparts++; } else { direct_sample(r, np, sn, ct, sz, nparts); }
                    continue;
                }
                var lo_ct = ct; var lo_sz = sz; var hi_ct = ct; var hi_sz = sz;
                var nu = u; var nv = v; var ndu2 = dd.x; var ndv2 = dd.y; var half: vec3f;
                if (dd.x > dd.y) {
                    nu = u * 0.5; ndu2 = dd.x * 0.25; half = u * 0.5;
                    lo_sz.x = sz.x >> 1u; lo_ct.x = ct.x - lo_sz.x; hi_sz.x = sz.x >> 1u; hi_ct.x = ct.x + hi_sz.x;
                } else {
                    nv = v * 0.5; ndv2 = dd.y * 0.25; half = v * 0.5;
                    lo_sz.y = sz.y >> 1u; lo_ct.y = ct.y - lo_sz.y; hi_sz.y = sz.y >> 1u; hi_ct.y = ct.y + hi_sz.y;
                }
                let nmp = f32(i32(dd.z) / 2);
                // push hi first so lo is processed first (recursion order)
                s_cent[top] = cent + half; s_u[top] = nu; s_v[top] = nv; s_d[top] = vec3f(ndu2, ndv2, nmp); s_ct[top] = hi_ct; s_sz[top] = hi_sz;
                top++;
                s_cent[top] = cent - half; s_u[top] = nu; s_v[top] = nv; s_d[top] = vec3f(ndu2, ndv2, nmp); s_ct[top] = lo_ct; s_sz[top] = lo_sz;
                top++;
            }
        }
    }
}

/// Direct contribution of every source (`direct`): at -dt 0 every sample is tested as
/// it is met; else the sorted, thresholded tests (see NCAND).
fn direct(r: Node, np: NormDat) {
    if (mute) { return; }   // light this thread does not count (see `tk`)
    cd_rc = node_rc;
    if (P.dt <= 0.0) { cd_phase = 0u; direct_walk(r, np); return; }
    cd_phase = 1u; cd_n = 0u; cd_all = 0u; cd_rest = 0.0; cd_rest_young = false;
    let rs0 = rs;
    direct_walk(r, np);
    let rs1 = rs;
    let ncnts = cd_all;
    if (ncnts == 0u) { return; }
    let nshadcheck = u32(pow(f32(ncnts), P.dc) + 0.5);
    let ourthresh = P.dt / r.weight;
    var hits = 0u;
    var hwt = 0.0;
    var sn = 0u;
    while (sn < ncnts) {
        work++;
        if (sn >= MINSHADCNT) {
            let rem = cd_tail(sn, ncnts) - cd_tail(sn + nshadcheck, ncnts);
            if (rem < ourthresh * bright(cd_rc) && all_mature(sn)) { break; }
        }
        if (sn >= cd_n) {
            // past the kept samples: the rest are all tested, met again in the walk
            cd_phase = 2u; cd_all = 0u; cd_hits = hits; cd_hwt = hwt;
            rs = rs0; direct_walk(r, np); rs = rs1;
            hits = cd_hits; hwt = cd_hwt;
            sn = ncnts;
            break;
        }
        let c = sn;
        let src = cd_id[c].x;
        let t = test_sample(r, src, cd_dir[c].xyz, cd_val[c], cd_src[c]);
        if (t.w > 0.0) { add_direct(r, t.xyz); hits++; }
        hwt += src_rate(src);
        sn++;
    }
    if (sn >= ncnts) { return; }
    // the untested rest, at their sources' hit rates scaled by this point's
    let f = select(0.5, f32(hits) / hwt, hwt > FTINY);
    for (var c = sn; c < cd_n; c++) {
        let prob = f * src_rate(cd_id[c].x);
        let v = cd_val[c];
        add_direct(r, select(v, v * prob, prob < 1.0));
    }
    if (cd_n < ncnts) {
        cd_phase = 3u; cd_all = 0u; cd_prob = f;
        rs = rs0; direct_walk(r, np); rs = rs1;
    }
}

// -------- ambient (ambient.rs, -aa 0)
fn square2disk(sx: f32, sy: f32) -> vec2f {
    let a = 2.0 * sx - 1.0;
    let b = 2.0 * sy - 1.0;
    var r: f32; var phi: f32;
    if (a > -b) {
        if (a > b) { r = a; phi = (PI / 4.0) * (b / a); } else { r = b; phi = (PI / 4.0) * (2.0 - a / b); }
    } else if (a < b) {
        r = -a; phi = (PI / 4.0) * (4.0 + b / a);
    } else {
        r = -b;
        phi = select(0.0, (PI / 4.0) * (6.0 - a / b), b != 0.0);
    }
    r *= 0.9999999;
    return vec2f(r * cos(phi), r * sin(phi));
}

/// Indirect irradiance (`multambient` with -aa 0): queue a hemisphere whose
/// samples are drawn lazily, in the CPU's order.
fn multambient(aval: vec3f, r: Node, nrm: vec3f) {
    if (P.ad <= 0 || r.amb_depth >= P.ab) { node_rc += aval * P.av; gather(r.cp * aval * P.av, r.dn); return; }
    if (P.defer >= 0 && r.amb_depth == P.defer) {
        // noted for the host's cache passes instead of sampled here
        if (intens(aval) <= FTINY) { return; }
        if ((P.flags & 16u) != 0u) {
            // a replay: the value the host found for this evaluation (`complete`), so that
            // `direct`'s -dt test sees the node's ambient, as Radiance's does
            let h = RVAL[cur_ray];
            let k = TS[cur_ray].rq;
            if (k >= bitcast<u32>(h.y)) { set_fail(FAIL_REPLAY); return; }
            TS[cur_ray].rq = k + 1u;
            let v = aval * RVAL[P.nrays + bitcast<u32>(h.x) + k].xyz;
            node_rc += v;
            gather(r.cp * v, r.dn);
            return;
        }
        let qi = atomicAdd(&PENDING[1], 1u);
        if (qi >= P.qcap) { set_fail(FAIL_ITEMS); return; }
        var q: Query;
        q.pos = r.rop; q.ray = cur_ray; q.ron = r.ron; q.weight = r.weight; q.nrm = nrm; q.rlvl = r.rlvl;
        q.coef = r.cp * aval; q.crtype = r.crtype; q.cext = r.cext;
        q.skip = select(NONE, r.surf, r.flat || r.kind == K_MESHTRI); q.skip_inst = r.inst;
        QOUT[qi] = q;
        return;
    }
    let rdot = dot(nrm, r.ron);
    let sgn = select(1.0, -1.0, rdot < 0.0);
    // samp_hemi's sample count
    var d = intens(aval);
    if (d <= FTINY) { return; }
    var wt = r.weight;
    d *= 0.8 * r.weight / (f32(P.ad) * P.lw + 1e-20);
    if (wt > d) { wt = d; }
    var n = u32(sqrt(f32(P.ad) * wt) + 0.5);
    if (n < 1u) { n = 1u; }
    var h: Item;
    h.kind = IT_HEMI;
    h.rtype = select(RAMBIENT, TAMBIENT, sgn < 0.0);
    h.crtype = r.crtype;
    h.rlvl = r.rlvl;
    h.org = r.rop;
    h.weight = r.weight;
    h.dir = r.dir;
    h.rmax = r.rmax;
    h.cp = r.cp;
    h.dist_before = r.dist_before;
    h.dn = r.dn;
    h.cext = r.cext;
    h.amb_depth = r.amb_depth;
    h.va = r.ron * sgn;
    h.n = n;
    h.k = n * n + 1u;
    h.vd = aval / f32(n * n);
    h.skip = select(NONE, r.surf, r.flat || r.kind == K_MESHTRI);
    h.skip_inst = r.inst;
    h.prot = r.rot;
    h.roul = 0u;
    am_carry(&h, r, h.rtype);
    push(h);
}

/// Pop an ambient hemisphere: set up its frame first (`samp_hemi`), then
/// generate the next sample (`ambsample`).
fn hemi_step(hin: Item) {
    var h = hin;
    if (h.k == h.n * h.n + 1u) {
        if (P.split > 1u && h.amb_depth == 0) {
            // the shares of a split ray sample this hemisphere together: they
            // must do it in one frame, or their cells no longer stratify it
            // (with a frame per share the noise grew 3.5x: cornell_box mc
            // scatter 0.87% vs 0.25% at split 16). The frame's random numbers
            // come from the point, which every share has.
            let keep = rs;
            let o = bitcast<vec3u>(h.org);
            rs = vec4u(mix32(o.x ^ 0x9E3779B9u), mix32(o.y ^ mix32(o.x)), mix32(o.z ^ 0x85EBCA6Bu) | 1u, mix32(o.y + o.z));
            h.vb = perpendicular(h.va);
            rs = keep;
        } else {
            h.vb = perpendicular(h.va);
        }
        h.vc = cross(h.va, h.vb);
        h.k = h.n * h.n;
    }
    if (h.k == 0u) { return; }
    h.k -= 1u;
    let split_here = P.split > 1u && h.amb_depth == 0;
    if (split_here) {
        // this thread's next cell: the largest index <= h.k that is tk mod split
        let r = h.k % P.split;
        let back = select(r + P.split - tk, r - tk, r >= tk);
        if (back > h.k) { return; }
        h.k -= back;
    }
    let idx = h.k;
    if (h.k > 0u) { push(h); }
    // the cell's light is this thread's to count
    if (split_here) { mute = false; }
    // the parent ray, as rayorigin sees it
    var r: Node;
    r.rop = h.org; r.rot = h.prot; r.weight = h.weight; r.rlvl = h.rlvl; r.crtype = h.crtype; r.rmax = h.rmax;
    r.cext = h.cext; r.amb_depth = h.amb_depth + 1; r.dist_before = h.dist_before; r.cp = h.cp; r.dn = h.dn;
    r.surf = h.skip; r.inst = h.skip_inst; r.flat = true; r.kind = 0u;
    am_node(&r, h);
    var c = rayorigin(r, h.rtype, h.vd, true);
    if (c.weight <= 0.0) { return; }
    if (!roulette(&c)) { return; }
    let i = idx / h.n; let j = idx % h.n;
    let ns = f32(h.n);
    let s0 = rand(); let s1 = rand();
    let xy = square2disk((f32(j) + s1) / ns, (f32(i) + s0) / ns);
    let zd = sqrt(max(1.0 - xy.x * xy.x - xy.y * xy.y, 0.0));
    c.dir = normalize(h.vb * xy.x + h.vc * xy.y + h.va * zd);
    push(c);
}

/// gaussamp's transmitted sample, drawn when popped.
fn gausst_step(g: Item) {
    var r: Node;
    r.rop = g.org; r.rot = g.prot; r.weight = g.weight; r.rlvl = g.rlvl; r.crtype = g.crtype; r.rmax = g.rmax;
    r.cext = g.cext; r.amb_depth = g.amb_depth; r.dist_before = g.dist_before; r.cp = g.cp; r.dn = g.dn;
    r.surf = g.skip; r.inst = g.skip_inst; r.flat = true; r.kind = 0u;
    am_node(&r, g);
    var c = rayorigin(r, TSPECULAR, g.vd, true);
    if (c.weight <= 0.0) { return; }
    if (!roulette(&c)) { return; }
    for (var tr = 0; tr < 10; tr++) {
        work++;
        let phi = 2.0 * PI * rand();
        let rv1 = ssjit(rand());
        let d = select(sqrt(g.alpha2 * -log(rv1)), 1.0, rv1 <= FTINY);
        let dir = g.vc + (g.va * cos(phi) + g.vb * sin(phi)) * d;
        if (dot(dir, g.dir) >= -FTINY) { continue; }   // g.dir holds ron
        c.dir = normalize(dir);
        push(c);
        return;
    }
}

// -------- materials
/// plastic, metal, trans (`m_normal`); returns the direct-light data (`ND_NONE`: no `direct`).
fn m_normal(rin: Node, mi: u32, pc: vec3f) -> NormDat {
    var r = rin;
    let mf = D[OFF_MAT + 16u * mi + 2u];
    let has_trans = (mf & 2u) != 0u;
    if (r.rod < 0.0 && (P.flags & 2u) == 0u) { raytrans(r); return nd_none(); }
    // pc: raytexture, before the flip (rayshade_mat)
    if (r.rod < 0.0) { r.ron = -r.ron; r.rod = -r.rod; r.pert = -r.pert; }
    return shade_normal(r, mcol(mi) * pc, mp(mi, 0u), mp(mi, 1u), (mf & 1u) != 0u, has_trans, mp(mi, 2u), mp(mi, 3u));
}

/// No direct lighting to compute (a NormDat of kind ND_NONE).
fn nd_none() -> NormDat { var nd: NormDat; nd.kind = ND_NONE; return nd; }

/// `shade_normal`; the caller runs `direct` with the returned data (one call site
/// per kernel entry: lavapipe inlines every call, and `direct` is large).
fn shade_normal(r: Node, color: vec3f, spec: f32, rough: f32, metal: bool, has_trans: bool, trans: f32, tsp: f32) -> NormDat {
    var nd: NormDat;
    nd.mcolor = color; nd.scolor = vec3f(0.0); nd.specfl = 0u; nd.alpha2 = rough * rough; nd.rdiff = 0.0;
    nd.rspec = spec; nd.trans = 0.0; nd.tdiff = 0.0; nd.tspec = 0.0; nd.pnorm = r.ron; nd.pdot = r.rod;
    nd.prdir = r.dir; nd.rdir = r.dir;
    if (nd.alpha2 <= FTINY) { nd.specfl |= SP_PURE; }
    // a texfunc's perturbed normal (pack.rs allows textures on plastic/metal only)
    let hastexture = dot(r.pert, r.pert) > FTINY * FTINY;
    if (hastexture) { let pn = raynormal(r); nd.pnorm = pn.xyz; nd.pdot = pn.w; }
    if (r.flat && !hastexture) { nd.specfl |= SP_FLAT; }
    if (nd.pdot < 0.001) { nd.pdot = 0.001; }
    var fest = 0.0;
    if ((nd.specfl & SP_PURE) != 0u && nd.rspec >= FRESTHRESH) {
        fest = fresne(nd.pdot);
        nd.rspec += fest * (1.0 - nd.rspec);
    }
    if (has_trans) {
        nd.trans = trans * (1.0 - nd.rspec);
        nd.tspec = nd.trans * tsp;
        nd.tdiff = nd.trans - nd.tspec;
        if (nd.tspec > FTINY) {
            nd.specfl |= SP_TRAN;
            if ((nd.specfl & SP_PURE) == 0u && P.st >= nd.tspec - FTINY) { nd.specfl |= SP_TBLT; }
            nd.prdir = r.dir;
        }
    }
    nd.rdiff = 1.0 - nd.trans - nd.rspec;
    if (nd.rspec > FTINY) {
        nd.specfl |= SP_REFL;
        if (!metal) {
            nd.scolor = vec3f(nd.rspec);
        } else if (fest > FTINY) {
            nd.scolor = vec3f(fest) + nd.mcolor * (spec * (1.0 - fest));
        } else {
            nd.scolor = nd.mcolor * nd.rspec;
        }
        if ((nd.specfl & SP_PURE) == 0u && P.st >= nd.rspec - FTINY) { nd.specfl |= SP_RBLT; }
    }
    // stack order (LIFO): queue, last first: back ambient, front ambient,
    // gaussamp transmitted, (gaussamp reflected drawn now), pure reflection, pure
    // transmission; direct by the caller (draws no random numbers at -dj 0).
    var dodirect = false;
    if (!((nd.specfl & SP_PURE) != 0u && nd.rdiff <= FTINY && nd.tdiff <= FTINY)) {
        dodirect = true;
        if (nd.tdiff > FTINY) {
            let a = select(nd.mcolor * nd.tdiff, nd.mcolor * nd.trans, (nd.specfl & SP_TBLT) != 0u);
            multambient(a, r, -nd.pnorm);
        }
        if (nd.rdiff > FTINY) {
            var a = nd.mcolor * nd.rdiff;
            if ((nd.specfl & SP_RBLT) != 0u) { a += nd.scolor; }
            multambient(a, r, nd.pnorm);
        }
        if ((nd.specfl & SP_PURE) == 0u) { gaussamp(r, nd); }
    }
    // pure specular reflection
    if ((nd.specfl & (SP_REFL | SP_PURE | SP_RBLT)) == (SP_REFL | SP_PURE)) {
        var c = rayorigin(r, REFLECTED, nd.scolor, true);
        if (c.weight > 0.0) {
            var d = r.dir + nd.pnorm * (2.0 * nd.pdot);
            if (hastexture && dot(d, r.ron) <= FTINY) { d = r.dir + r.ron * (2.0 * r.rod); }
            c.dir = normalize(d);
            c.dn = dn_child(r, select(REL_MIRROR, REL_MIRROR_EXT, (nd.specfl & SP_FLAT) != 0u && (r.crtype & AMBIENT) != 0u));
            push(c);
        }
    }
    // pure specular transmission
    if ((nd.specfl & (SP_TRAN | SP_PURE | SP_TBLT)) == (SP_TRAN | SP_PURE)) {
        var c = rayorigin(r, TRANS, nd.mcolor * nd.tspec, true);
        if (c.weight > 0.0) {
            c.dir = nd.prdir;
            if (nd.tspec >= 1.0 - FTINY) { c.dn = dn_child(r, REL_PASS); }
            else if (nd.tspec > nd.tdiff + nd.rdiff) { c.dn = dn_child(r, REL_TRANS_EXT); }
            push(c);
        }
    }
    if (!dodirect) { nd.kind = ND_NONE; }
    return nd;
}

/// The second random number of a specular sample: below -ss 1 only that share of the lobe is
/// sampled (`1 - ss*rv`; -ss 0 gives the peak direction), as m_normal.rs does.
fn ssjit(rv: f32) -> f32 {
    if (P.ss >= 0.0 && P.ss < 1.0) { return 1.0 - P.ss * rv; }
    return rv;
}

/// Sample the Gaussian lobes (`gaussamp`, -ss <= 1.5: one sample each).
fn gaussamp(r: Node, np: NormDat) {
    let refl = (np.specfl & (SP_REFL | SP_RBLT)) == SP_REFL;
    let tran = (np.specfl & (SP_TRAN | SP_TBLT)) == SP_TRAN;
    if (!refl && !tran) { return; }
    let u = perpendicular(np.pnorm);
    let v = cross(np.pnorm, u);
    if (tran) {
        // drawn after the reflected sample's subtree, as on the CPU
        var g: Item;
        g.kind = IT_GAUSST;
        g.crtype = r.crtype; g.rlvl = r.rlvl; g.org = r.rop; g.weight = r.weight; g.dir = r.ron; g.rmax = r.rmax;
        g.cp = r.cp; g.dist_before = r.dist_before; g.cext = r.cext; g.amb_depth = r.amb_depth; g.dn = r.dn;
        g.va = u; g.vb = v; g.vc = np.prdir; g.vd = np.mcolor * np.tspec;
        g.skip = select(NONE, r.surf, r.flat || r.kind == K_MESHTRI); g.skip_inst = r.inst;
        g.prot = r.rot; g.alpha2 = np.alpha2; g.roul = 0u;
        am_carry(&g, r, TSPECULAR);
        push(g);
    }
    if (refl) {
        var c = rayorigin(r, RSPECULAR, np.scolor, true);
        if (c.weight > 0.0 && roulette(&c)) {
            for (var tr = 0; tr < 10; tr++) {
                work++;
                let phi = 2.0 * PI * rand();
                let rv1 = ssjit(rand());
                let d = select(sqrt(np.alpha2 * -log(rv1)), 1.0, rv1 <= FTINY);
                let hv = np.pnorm + (u * cos(phi) + v * sin(phi)) * d;
                let dd = -2.0 * dot(hv, r.dir) / (1.0 + d * d);
                let dir = r.dir + hv * dd;
                if (dot(dir, r.ron) <= FTINY) { continue; }
                c.dir = normalize(dir);
                push(c);
                break;
            }
        }
    }
}

fn m_glass(rin: Node, mi: u32, pc: vec3f) {
    var r = rin;
    if ((P.flags & 2u) == 0u && r.rod <= 0.0) { raytrans(r); return; }
    var mc = mcol(mi);
    let hastrans = intens(mc) > 1e-15;
    if (hastrans) { mc = max(mc, vec3f(1e-15)); }
    if (r.rod < 0.0) { r.ron = -r.ron; r.rod = -r.rod; r.pert = -r.pert; }
    // a texfunc's perturbed normal (m_glass.rs)
    let hastexture = dot(r.pert, r.pert) > FTINY * FTINY;
    var pnorm = r.ron;
    var pdot = r.rod;
    if (hastexture) { let pn = raynormal(r); pnorm = pn.xyz; pdot = pn.w; }
    let rindex = mp(mi, 0u);
    let n2 = rindex * rindex;
    let cos2 = sqrt((1.0 - 1.0 / n2) + pdot * pdot / n2);
    if (hastrans) { mc = pow(mc, vec3f(1.0 / cos2)); }
    let r1e = pow((pdot - rindex * cos2) / (pdot + rindex * cos2), 2.0);
    let r1m = pow((1.0 / pdot - rindex / cos2) / (1.0 / pdot + rindex / cos2), 2.0);
    // reflection (pushed first: traced after the transmission)
    let dd = mc * mc;
    let rc = 0.5 * r1e * (1.0 + (1.0 - 2.0 * r1e) * dd) / (1.0 - r1e * r1e * dd) + 0.5 * r1m * (1.0 + (1.0 - 2.0 * r1m) * dd) / (1.0 - r1m * r1m * dd);
    var c = rayorigin(r, REFLECTED, rc, true);
    if (c.weight > 0.0) {
        c.dir = normalize(r.dir + pnorm * (2.0 * pdot));
        c.dn = dn_child(r, select(REL_MIRROR, REL_MIRROR_EXT, r.flat && (!hastexture || (r.crtype & AMBIENT) != 0u)));
        push(c);
    }
    if (hastrans) {
        let tc = (0.5 * (1.0 - r1e) * (1.0 - r1e) * mc / (1.0 - r1e * r1e * mc * mc)
            + 0.5 * (1.0 - r1m) * (1.0 - r1m) * mc / (1.0 - r1m * r1m * mc * mc)) * pc;
        var t = rayorigin(r, TRANS, tc, true);
        if (t.weight > 0.0) {
            t.dir = r.dir;
            if (hastexture && (r.crtype & (SHADOW | AMBIENT)) == 0u && !r.smoothed) {
                let d = r.dir + r.pert * (2.0 * (1.0 - rindex));
                if (length(d) > 0.0) { t.dir = normalize(d); }
            }
            if (!hastexture || (r.crtype & (SHADOW | AMBIENT)) != 0u) { t.dn = dn_child(r, REL_TRANS_EXT); }
            push(t);
        }
    }
}

fn mylog(x: f32) -> f32 { if (x < 1e-38) { return -100.0; } if (x >= 1.0) { return 0.0; } return log(x); }
fn extinction(c: vec3f, pc: vec3f) -> vec3f { return -vec3f(mylog(c.x * pc.x), mylog(c.y * pc.y), mylog(c.z * pc.z)); }

/// dielectric (`m_dielectric`): may change this ray's extinction, so it
/// returns the node with `cp` updated by the caller afterwards.
fn m_dielectric(rin: Node, mi: u32, pc: vec3f) {
    var r = rin;
    let c1 = mcol(mi);
    var cos1 = r.rod;
    var dnorm = r.ron;
    var nratio = mp(mi, 0u);
    var ctrans: vec3f;
    // interface (flag 1): the medium on the normal's side is colour 2 (words 9..11),
    // index 2 (word 8)
    let iface = (D[OFF_MAT + 16u * mi + 2u] & 1u) != 0u;
    if (iface) { nratio /= mp(mi, 1u); }
    let c2 = dv3(OFF_MAT + 16u * mi + 9u);
    if (cos1 < 0.0) {
        cos1 = -cos1; dnorm = -dnorm;
        r.cext = extinction(c1, pc);
        ctrans = select(vec3f(0.0), extinction(c2, pc), iface);
    } else {
        nratio = 1.0 / nratio;
        ctrans = extinction(c1, pc);
        if (iface) { r.cext = extinction(c2, pc); }
    }
    // the ray's own extinction (rayparticipate) scales everything it returns
    let e = r.cext * r.rot;
    r.cp *= vec3f(ext1(e.x), ext1(e.y), ext1(e.z));
    let d2 = 1.0 - nratio * nratio * (1.0 - cos1 * cos1);
    // (distance: flat and untextured or an ambient ray, as m_dielectric.rs)
    let dflat = r.flat && (dot(r.pert, r.pert) <= FTINY * FTINY || (r.crtype & AMBIENT) != 0u);
    var refl = 1.0;
    var tchild: Item; var have_t = false;
    if (d2 >= FTINY) {
        let cos2 = sqrt(d2);
        let a = (cos1 - nratio * cos2) / (cos1 + nratio * cos2);
        let b = (1.0 / cos1 - nratio / cos2) / (1.0 / cos1 + nratio / cos2);
        refl = 0.5 * (a * a + b * b);
        let trans = (1.0 - refl) * nratio * nratio;
        tchild = rayorigin(r, REFRACTED, vec3f(trans), true);
        if (tchild.weight > 0.0) {
            tchild.dir = normalize(r.dir * nratio + dnorm * (nratio * cos1 - cos2));
            tchild.cext = ctrans;
            if (dflat || abs(nratio - 1.0) <= FTINY) { tchild.dn = dn_child(r, REL_TRANS_EXT); }
            have_t = true;
        }
    }
    var c = rayorigin(r, REFLECTED, vec3f(refl), true);
    if (c.weight > 0.0) {
        c.dir = normalize(r.dir + dnorm * (2.0 * cos1));
        c.dn = dn_child(r, select(REL_MIRROR, REL_MIRROR_EXT, dflat));
        push(c);
    }
    if (have_t) { push(tchild); }
}

fn distglow(mi: u32, d: f32) -> bool {
    return mtype(mi) == M_GLOW && mp(mi, 0u) >= -FTINY && d > mp(mi, 0u);
}

/// Emitters (`m_light`) for rays that are not shadow rays.
fn m_light(r: Node, mi: u32, pc: vec3f) {
    let mt = mtype(mi);
    if ((r.crtype & (AMBIENT | SPECULAR)) != 0u && !(r.rod < 0.0 || distglow(mi, r.rot))) { return; }
    if (mt == M_ILLUM) { raytrans(r); return; }
    if (!((P.flags & 1u) != 0u || distglow(mi, r.dist_before + r.rot))) { return; }
    if (r.rod < 0.0) { if ((P.flags & 2u) == 0u) { raytrans(r); } return; }
    if (mt == M_LIGHT && D[OFF_MAT + 16u * mi + 2u] == 1u && spot_out(mp(mi, 0u), dv3(OFF_MAT + 16u * mi + 8u), r.dir)) { return; }
    gather(r.cp * mcol(mi) * pc, r.dn);
}

/// Shade one node with the material of its modifier (`rayshade` / `raycont`).

/// `rayshade` with the GPU material `mi` (also the miss path's distant source).
/// The material's pattern is evaluated here, once, before the material (the CPU's
/// materials call `raytexture` before flipping the surface; where they return
/// before it the value is unused).
fn rayshade_mat(rin: Node, mi0: u32) {
    var r = rin;
    var mi = mi0;
    var nd = nd_none();
    node_rc = vec3f(0.0);
//#if AMAT
    // antimatter: passed on, or shaded with its first modifier (flipped)
    if (mi != MAT_IRR && mtype(mi) == M_ANTI) { mi = m_clip(&r, mi); if (mi == NONE) { return; } }
//#endif
    // -i (rayshade's irradiance hack): what primary rays, and rays transmitted from them,
    // meet is a white Lambertian, except light sources; transparent materials pass them on
    if (mi != MAT_IRR && (P.flags & 4u) != 0u && (r.crtype & ~(PRIMARY | TRANS)) == 0u) {
        let t0 = mtype(mi);
        if (t0 != M_VOID && t0 != M_LIGHT && t0 != M_ILLUM && t0 != M_GLOW) {
            let tf = (D[OFF_MAT + 16u * mi + 2u] & 2u) != 0u && (t0 == M_NORMAL || t0 == M_ANISO || t0 == 10u);
            if (t0 == M_GLASS || t0 == M_DIELECTRIC || tf) { raytrans(r); return; }
            if (r.rod < 0.0) { r.ron = -r.ron; r.rod = -r.rod; r.pert = -r.pert; }
            mi = MAT_IRR;
        }
    }
    if (mi == MAT_IRR) {
        // -I: a Lambertian surface of reflectance pi at the ray's origin (render_main); -i: the surface hit
        nd = shade_normal(r, vec3f(PI), 0.0, 0.0, false, false, 0.0, 0.0);
    } else {
//#if MIRROR
        // a mirror's alternate material
        if (mtype(mi) == M_MIRROR) { mi = mirror_alt(r, mi); if (mi == NONE) { return; } }
//#endif
        let mt = mtype(mi);
        var pc = vec3f(1.0);
        var rt = r;
        // (pert accumulates: a mixture's part inherits the perturbation of a texture before it)
        // not where the CPU's material transmits a back face (without -bv) before raytexture
        // (a pattern recursing too deep fails the ray, FAIL_RECURSION)
        let tex_used = !(r.rod < 0.0 && (P.flags & 2u) == 0u) || mt == M_DIELECTRIC || mt == M_MIX;
        if (mt != M_VOID && tex_used) { let tx = raytexture(mi, r); pc = tx.pc; rt.pert = r.pert + tx.pert; }
    //#if ORIENT
        // the orientation frame of ashik2/plastic2 (one call site), for the surface as the
        // material sees it (flipped when seen from behind with -bv+; unused if it transmits)
        var fr: Frame;
        if (mt == M_ASHIK || mt == M_ANISO) {
            var rf = r;
            if (r.rod < 0.0) { rf.ron = -r.ron; rf.rod = -r.rod; }
            fr = orient_frame(D[OFF_MAT + 16u * mi + 12u], rf, rf.ron);
        }
//#endif
        switch mt {
            case 0u: { raytrans(r); }
//#if NORMAL
            case 1u: { nd = m_normal(rt, mi, pc); }
//#endif
//#if GLASS
            case 2u: { m_glass(rt, mi, pc); }
//#endif
//#if DIELECTRIC
            case 3u: { m_dielectric(r, mi, pc); }
//#endif
            case 4u, 5u, 6u: { m_light(r, mi, pc); }
//#if ASHIK
            case 7u: { nd = m_ashik(r, mi, pc, fr); }
//#endif
//#if ANISO
            case 8u: { nd = m_aniso(r, mi, pc, fr); }
//#endif
//#if MIX
            case 9u: { raymixture(rt, mi); }
//#endif
//#if BRDF
            case 10u: { nd = m_brdf2(rt, mi, pc); }
//#endif
//#if TEXT
            case 11u: { raymixtext(rt, mi); }
//#endif
//#if MIRROR
            case 13u: { m_mirror(rt, mi, pc); }
//#endif
            default: { raytrans(r); }
        }
    }
    // the one `direct` call of the path tracer (the CPU's materials call it last)
    if (nd.kind != ND_NONE) { direct(r, nd); }
}

// material families in their own files (crates/gpu/src/wgsl/), kept by their //#if blocks
//{{MATERIALS}}

fn node_from(c: Item) -> Node {
    var r: Node;
    r.org = c.org; r.dir = c.dir; r.weight = c.weight; r.rlvl = c.rlvl; r.crtype = c.crtype; r.rmax = c.rmax;
    r.cext = c.cext; r.amb_depth = c.amb_depth; r.dist_before = c.dist_before; r.cp = c.cp;
    r.rop = c.org; r.ron = -c.dir; r.rod = 1.0; r.rot = FHUGE; r.sdb = 0.0; r.pert = vec3f(0.0); r.smoothed = false; r.surf = NONE; r.inst = NONE; r.kind = 0u; r.flat = false;
    r.clip = c.clip; r.newc = c.clip; r.cnt = c.cnt; r.amk = 0u;
    r.dn = c.dn & 0xFFu;
    return r;
}

/// Phong smoothing as a perturbation of the geometric normal (`localhit`): the smoothed
/// normal turned to the geometric normal's side, minus it; zero without one.
fn smooth_pert(h: Best) -> vec3f {
    if (all(h.sn == vec3f(0.0))) { return vec3f(0.0); }
    let sn = select(h.sn, -h.sn, dot(h.sn, h.normal) < 0.0);
    return sn - h.normal;
}

/// What a popped item leaves to shade: node `r` with GPU material `mi` (`go`). The
/// render loop makes the one `rayshade_mat` call of the kernel from it: drivers inline
/// every function, so each call site would be a whole copy of every material.
struct Shade {
    r: Node,
    mi: u32,
    go: bool,
}

/// Trace one ray (`raytrace`): nearest surface, or a distant source, or nothing; the
/// shading is returned, not done (see `Shade`).
fn raytrace(c: Item, primary: bool, o: ptr<function, RayOut>) -> Shade {
    var sh: Shade;
    sh.go = false;
    var r = node_from(c);
    let tmax = select(FHUGE, r.rmax, r.rmax > FTINY);
    let h = world_intersect(r.org, r.dir, tmax, c.skip, c.skip_inst);
    r.dn = dn_open(c, select(FHUGE, h.t, h.surf != NONE));
    if (h.surf != NONE) {
        r.rot = h.t; r.rop = r.org + r.dir * h.t; r.ron = h.normal; r.rod = h.rod;
        r.surf = h.surf; r.inst = h.inst; r.kind = h.kind;
        r.flat = h.kind == K_POLY || h.kind == K_RING;
        r.pert = smooth_pert(h);
        r.smoothed = any(h.sn != vec3f(0.0));
        if (primary) {
            (*o).dist = h.t; (*o).point = r.rop; (*o).normal = h.normal;
            (*o).obj = D[OFF_SURF + 4u * h.surf + 2u]; (*o).modifier = h.modifier; (*o).surf = h.surf; (*o).inst = h.inst;
        }
        // antimatter (raycont): a surface whose modifier is in the clip set is passed
        let clipped = (r.clip & am_bit(h.modifier)) != 0u;
        // rayparticipate: the ray's extinction over its length (a dielectric handles its
        // own, also where an antimatter shades with one: the CPU applies the ray's
        // extinction after shading, with the value the dielectric set)
        var smi = mat_of(h.modifier);
//#if AMAT
        if (!clipped && mtype(smi) == M_ANTI) { let a = am_shades(smi, r.cnt); if (a != NONE) { smi = a; } }
//#endif
        if (clipped || mtype(smi) != M_DIELECTRIC) {
            let e = r.cext * r.rot;
            r.cp *= vec3f(ext1(e.x), ext1(e.y), ext1(e.z));
        }
        r.amk = am_mask(h.modifier);
        if (clipped) { raytrans(r); return sh; }
        sh.r = r; sh.mi = mat_of(h.modifier); sh.go = true;   // rayshade
        return sh;
    }
    if (r.rmax > FTINY) { return sh; }
    let sn = sourcehit(r.dir, r.crtype);
    if (sn == NONE) { return sh; }
    let sbase = sb(sn);
    if (primary) { (*o).obj = D[sbase + 1u]; (*o).modifier = D[sbase + 24u]; }
    r.amk = am_mask(D[sbase + 24u]);
    // rayparticipate at rot = FHUGE: nothing distant is seen from inside an absorbing medium
    let e = r.cext * r.rot;
    r.cp *= vec3f(ext1(e.x), ext1(e.y), ext1(e.z));
    sh.r = r; sh.mi = D[sbase + 3u]; sh.go = true;
    return sh;
}

// Per-thread state between dispatches (the kernel is resumable: each dispatch
// processes items until the thread's loop-iteration budget `P.budget` is spent).
struct ThreadState {
    rng: vec2u,     // PCG32 state (the increment is constant: RAYS[i].rng.zw)
    sp: u32,
    guard: u32,
    acc: vec3f,
    flags: u32,     // bit0 first (next ray is the primary), bit1 done, bits 8.. fail code
    ndn: u32,       // distance nodes noted (`dn_open`)
    rq: u32,        // replay: ambient values of RVAL taken so far (`multambient`)
    dn: array<vec4f, DMAX>,
}
@group(0) @binding(6) var<storage, read_write> TS: array<ThreadState>;
@group(0) @binding(7) var<storage, read_write> PENDING: array<atomic<u32>>;

@compute @workgroup_size(WG)
fn render_main(@builtin(global_invocation_id) gid: vec3u) {
    let i = gid.x;
    if (i >= P.nrays) { return; }
    let ri = RAYS[i];
    tk = ri.valid >> 16u;
    mute = false;
    cur_ray = i;
    sbase = i * NSTACK;
    work = 0u;
    var o: RayOut;
    var first: bool;
    var guard: u32;
    // effective distances for record samples, and for radiance rays where -ol / -z is
    // wanted (flag 8, RenderParams::eff_dist; share 0 of a split ray: its light, without
    // the other shares' cells)
    dtrack = (P.mode == 3u || (P.mode == 0u && (P.flags & 8u) != 0u)) && tk == 0u;
    if (P.npass == 0u) {
        TS[i].ndn = 0u;
        TS[i].rq = 0u;
        fail = 0u;
        rs = ri.rng;
        acc = vec3f(0.0);
        sp = 0u;
        o.obj = NONE; o.modifier = NONE; o.surf = NONE; o.inst = NONE; o.dist = FHUGE; o.point = ri.org;
        if ((ri.valid & 1u) == 0u) {
            o.failed = 0u; o.value = vec3f(0.0); OUT[i] = o;
            TS[i].flags = 2u;
            return;
        }
        var c: Item;
        c.kind = IT_RAY; c.rtype = PRIMARY; c.crtype = PRIMARY; c.rlvl = 0; c.org = ri.org; c.weight = 1.0; c.dir = ri.dir;
        c.rmax = ri.rmax; c.cp = vec3f(1.0); c.dist_before = 0.0; c.cext = vec3f(0.0); c.amb_depth = 0; c.roul = 0u;
        c.skip = NONE; c.skip_inst = NONE;
        c.dn = DN_NONE | (REL_ROOT << 8u);
        if (P.mode == 3u) {
            // a record's sample ray, from its level
            let s = SAMP[i];
            c.rtype = s.rtype; c.crtype = s.crtype; c.rlvl = s.rlvl; c.weight = s.weight; c.cext = s.cext;
            c.amb_depth = s.level; c.skip = s.skip; c.skip_inst = s.skip_inst; c.rmax = 0.0;
        }
        if (P.mode == 1u) {
            // -I: a Lambertian surface of reflectance pi at the origin, facing the ray
            var r = node_from(c);
            r.org = ri.org + ri.dir * 1.1e-4;
            r.dir = -ri.dir;
            r.rot = 1e-5;
            r.rop = r.org + r.dir * r.rot;
            r.ron = ri.dir;
            r.rod = 1.0;
            o.dist = r.rot; o.point = r.rop; o.normal = r.ron;
            mute = tk != 0u;
            push_shade(r, MAT_IRR, 1.0);   // shaded in the loop (`M_IRR` in rayshade_mat)
        } else {
            mute = tk != 0u;
            push(c);
        }
        first = P.mode != 1u;
        guard = 0u;
    } else {
        let st = TS[i];
        if ((st.flags & 2u) != 0u) { return; }
        rs = vec4u(st.rng, ri.rng.zw);
        sp = st.sp;
        guard = st.guard;
        acc = st.acc;
        first = (st.flags & 1u) != 0u;
        fail = st.flags >> 8u;
        o = OUT[i];
    }
    while (sp > 0u && guard < MAXITEMS && work < P.budget && fail == 0u) {
        work++;
        guard++;
        sp--;
        var it = STK[sbase + sp];
        mute = (it.roul & 2u) != 0u;
        if (it.kind == IT_HEMI) { hemi_step(it); continue; }
        if (it.kind == IT_GAUSST) { gausst_step(it); continue; }
//#if ANISO
        if (it.kind == IT_AGAUSST) { agausst_step(it); continue; }
//#endif
        var sh: Shade;
        if (it.kind == IT_SHADE) {
            sh = shade_step(it);
        } else {
            if (!roulette(&it)) { continue; }
            sh = raytrace(it, first, &o);
            first = false;
        }
        // the kernel's one rayshade call site (see `Shade`)
        if (sh.go) { rayshade_mat(sh.r, sh.mi); }
    }
    if (sp > 0u && fail == 0u) {
        if (guard >= MAXITEMS) {
            set_fail(FAIL_ITEMS);
        } else if (work < P.budget) {
            // every loop ended early: the driver's loop limiter (llvmpipe: 65535
            // iterations per invocation) cut this dispatch short
            set_fail(FAIL_LIMIT);
        } else {
            // budget spent: save the state, continue in the next dispatch
            TS[i].rng = rs.xy; TS[i].sp = sp; TS[i].guard = guard; TS[i].acc = acc; TS[i].flags = select(0u, 1u, first);
            OUT[i] = o;
            atomicAdd(&PENDING[0], 1u);
            return;
        }
    }
    o.deff = select(o.dist, dn_distance(o.dist), dtrack);
    if ((P.flags & 16u) != 0u && TS[i].rq != bitcast<u32>(RVAL[i].y)) { set_fail(FAIL_REPLAY); }
    let v = acc;
    if (!(abs(v.x) < 1e30 && abs(v.y) < 1e30 && abs(v.z) < 1e30)) { set_fail(FAIL_NONFINITE); }
    if (fail != 0u) {
        o.failed = fail; o.value = vec3f(0.0);
    } else {
        o.failed = 0u; o.value = v;
    }
    OUT[i] = o;
    TS[i].flags = 2u;
}
//#endif
