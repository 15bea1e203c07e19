// Irradiance cache lookups on the GPU: the twin of the CPU's `sumambient`
// (crates/render/src/ambient.rs, Radiance's ambient.c), one thread per query,
// over the cache flattened by `AmbCache::flat` (octree nodes, node lists,
// records; positions relative to the scene centre, f32).
//
// Same walk and acceptance tests as the CPU: children before the node's own
// list, the early return when the children's weight is enough, the level and
// weight order of each list, the normal, position and Hessian-radius tests,
// gradient extrapolation (`extambient`). A record with corral flags in the
// query's direction gets the CPU's leak test (`plugaleak`, a ray cast through
// transparent surfaces with the kernel's `world_intersect`): this file is
// appended to the cast-only kernel (shader.rs, `KernelOpts::amblook`), its own
// buffers in bind group 1. Only an octree deeper than DEPTH leaves a query to
// the host (flag `host`), which then looks it up itself.

struct LookParams {
    n: u32,
    nnodes: u32,
    aa: f32,
    minarad: f32,
    cube_org: vec3f,
    cube_size: f32,
}

struct LookIn {
    pos: vec3f, weight: f32,
    ron: vec3f, level: i32,
    nrm: vec3f, skip: u32,      // skip: the surface the query is on if planar (NONE_U: none)
    skip_inst: u32, seqlim: u32, q1: u32, q2: u32,   // seqlim: only records whose seq (word 21) is at most this
}

struct LookOut {
    acol: vec3f, wsum: f32,
    host: u32, leaks: u32, p1: u32, p2: u32,
}

@group(1) @binding(0) var<uniform> LP: LookParams;
@group(1) @binding(1) var<storage, read> ANODES: array<vec4u>;
@group(1) @binding(2) var<storage, read> AKEYS: array<u32>;
@group(1) @binding(3) var<storage, read> AREC: array<f32>;
@group(1) @binding(4) var<storage, read> LIN: array<LookIn>;
@group(1) @binding(5) var<storage, read_write> LOUT: array<LookOut>;

const REC_WORDS: u32 = 24u;   // AmbFlat::REC_WORDS
const NONE_U: u32 = 0xffffffffu;
const PI_F: f32 = 3.14159265358979;
const DEPTH: u32 = 32u;

fn arv3(r: u32, k: u32) -> vec3f { let b = r * REC_WORDS + k; return vec3f(AREC[b], AREC[b + 1u], AREC[b + 2u]); }
fn arf(r: u32, k: u32) -> f32 { return AREC[r * REC_WORDS + k]; }
fn aru(r: u32, k: u32) -> u32 { return bitcast<u32>(AREC[r * REC_WORDS + k]); }

// walk frames
var<private> f_node: array<u32, DEPTH>;
var<private> f_c0: array<vec3f, DEPTH>;
var<private> f_s: array<f32, DEPTH>;
var<private> f_next: array<u32, DEPTH>;
var<private> f_w: array<f32, DEPTH>;

var<private> al_acol: vec3f;
var<private> al_host: bool;
var<private> al_leaks: u32;   // leak tests cast (diagnostics, LookOut.leaks)

/// `plugaleak` (ambient.rs) for a record at `apos` with normal `andir` whose corral flag
/// covers the query's direction: does an opaque surface lie between the query and the
/// record's hemisphere (the cone of 70 degrees around its normal)?
fn leaks(q: LookIn, apos: vec3f, andir: vec3f) -> bool {
    let cost70sq = 0.1169778;
    let vdif = apos - q.pos;
    let normdot = dot(andir, q.ron);
    let ndotd = dot(vdif, q.ron);
    let nadotd = dot(vdif, andir);
    let a = normdot * normdot - cost70sq;
    let b = 2.0 * (normdot * ndotd - nadotd * cost70sq);
    let c = ndotd * ndotd - dot(vdif, vdif) * cost70sq;
    // the larger root of a t^2 + b t + c (`quadratic`: fewer than two roots is a leak)
    if (abs(a) <= 1e-6) { return true; }
    let hb = 0.5 * b;
    let disc = hb * hb - a * c;
    if (disc <= 1e-12) { return true; }
    let sq = sqrt(disc);
    let root = max((-hb - sq) / a, (-hb + sq) / a);
    if (root <= 1e-6) { return false; }
    var dir = vdif + andir * root;
    var rmax = length(dir);
    if (rmax == 0.0) { return false; }
    dir = dir / rmax;
    var org = q.pos;
    var skip = q.skip;
    var skip_inst = q.skip_inst;
    for (var guard = 0; guard < 100; guard++) {
        let h = world_intersect(org, dir, rmax, skip, skip_inst);
        if (h.surf == NONE) { return false; }
        // an opaque material blocks (rank 2); void and transparent ones let the test go on
        if (rank(h.modifier) == 2u) { return true; }
        org = org + dir * h.t;
        rmax -= h.t;
        if (rmax <= 1e-6) { return false; }
        skip = select(NONE, h.surf, h.kind == K_POLY || h.kind == K_RING || h.kind == K_MESHTRI);
        skip_inst = h.inst;
    }
    return false;
}

/// The node's own list (`sumambient`'s loop over a node's records); adds to `al_acol`, returns the weight.
fn node_list(node: u32, q: LookIn, sgn: f32, aa: f32) -> f32 {
    let nd = ANODES[node];
    if (nd.z == 0u) { return 0.0; }
    let rop = q.pos;
    let ron = q.ron;
    let al = q.level;
    let wlim = 0.9 * q.weight;
    let first = AKEYS[nd.y];
    var maxangle = 10.0 * PI_F / 180.0 + aa;
    if (bitcast<i32>(aru(first, 18u)) <= al && q.weight < 0.6) {
        maxangle = (maxangle - PI_F / 2.0) * pow(q.weight, 0.13) + PI_F / 2.0;
    }
    let maxa2 = maxangle * maxangle;
    var w = 0.0;
    for (var k = 0u; k < nd.z; k++) {
        let ri = AKEYS[nd.y + k];
        let lvl = bitcast<i32>(aru(ri, 18u));
        let wt = arf(ri, 19u);
        if (lvl > al || (lvl == al && wt < wlim)) { break; }
        if (aru(ri, 21u) > q.seqlim) { continue; }
        let ndir = arv3(ri, 3u);
        let d0 = sgn * dot(ndir, ron);
        if (d0 <= 0.0) { continue; }
        let delta_r2 = max(2.0 - 2.0 * d0, 0.0);
        if (delta_r2 >= maxa2) { continue; }
        let ck0 = rop - arv3(ri, 0u);
        var d = dot(ck0, ndir);
        if (d < -LP.minarad * aa) { continue; }
        let rad0 = arf(ri, 12u);
        let rad1 = arf(ri, 13u);
        d = d / rad0;
        var delta_t2 = d * d;
        if (delta_t2 >= aa * aa) { continue; }
        let udir = arv3(ri, 6u);
        let vdir = cross(ndir, udir);
        let u = dot(ck0, udir);
        let v = dot(ck0, vdir);
        delta_t2 += (u / rad0) * (u / rad0) + (v / rad1) * (v / rad1);
        if (delta_t2 >= aa * aa) { continue; }
        let corral = aru(ri, 20u);
        if (corral != 0u) {
            var ang = atan2(v, u);
            if (ang < 0.0) { ang += 2.0 * PI_F; }
            if (((corral >> min(u32(ang * (16.0 / PI_F)), 31u)) & 1u) != 0u) {
                al_leaks++;
                if (leaks(q, arv3(ri, 0u), ndir)) { continue; }
            }
        }
        // extambient
        var e = 1.0;
        e += dot(rop - arv3(ri, 0u), udir * arf(ri, 14u) + vdir * arf(ri, 15u));
        let v1 = cross(ndir, q.nrm);
        e += dot(v1, udir * arf(ri, 16u) + vdir * arf(ri, 17u));
        e = clamp(e, 0.05, 20.0);
        if (e <= 0.05) { continue; }
        let ww = (1.0 - sqrt(delta_r2) / maxangle) * (1.0 - sqrt(delta_t2) / aa);
        al_acol += arv3(ri, 9u) * e * ww;
        w += ww;
    }
    return w;
}

@compute @workgroup_size(64)
fn amb_lookup_main(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= LP.n) { return; }
    let q = LIN[i];
    al_acol = vec3f(0.0);
    al_host = false;
    al_leaks = 0u;
    var out: LookOut;
    var wsum = 0.0;
    if (LP.nnodes > 0u && ANODES[0].w > 0u) {
        let aa = LP.aa;
        let sgn = select(1.0, -1.0, dot(q.ron, q.nrm) < 0.0);
        var sp = 1u;
        f_node[0] = 0u; f_c0[0] = LP.cube_org; f_s[0] = LP.cube_size; f_next[0] = 0u; f_w[0] = 0.0;
        loop {
            if (al_host) { break; }
            let t = sp - 1u;
            let nd = ANODES[f_node[t]];
            if (nd.x != NONE_U && f_next[t] < 8u) {
                let ci = f_next[t];
                f_next[t] = ci + 1u;
                let kid = nd.x + ci;
                if (ANODES[kid].w == 0u) { continue; }
                let s2 = f_s[t] * 0.5;
                var ck0 = f_c0[t];
                if ((ci & 1u) != 0u) { ck0.x += s2; }
                if ((ci & 2u) != 0u) { ck0.y += s2; }
                if ((ci & 4u) != 0u) { ck0.z += s2; }
                let lo = ck0 - vec3f(s2);
                let hi = ck0 + vec3f(2.0 * s2);
                if (any(q.pos < lo) || any(q.pos > hi)) { continue; }
                if (sp >= DEPTH) { al_host = true; break; }
                f_node[sp] = kid; f_c0[sp] = ck0; f_s[sp] = s2; f_next[sp] = 0u; f_w[sp] = 0.0;
                sp++;
                continue;
            }
            // children done: the node's own list unless they were enough
            var w = f_w[t];
            if (!(nd.x != NONE_U && w >= 0.05 && f_s[t] * 0.5 * aa > LP.minarad)) {
                w += node_list(f_node[t], q, sgn, aa);
            }
            sp--;
            if (sp == 0u) { wsum = w; break; }
            f_w[sp - 1u] += w;
        }
    }
    out.acol = al_acol;
    out.wsum = wsum;
    out.host = select(0u, 1u, al_host);
    out.leaks = al_leaks;
    LOUT[i] = out;
}
