// ---------------------------------------------------------------- antimatter (trace.rs `m_clip`, ray.rs clip sets)
// A ray's clip set (Ray::clipset: modifiers whose surfaces it passes through) is a bit
// mask over the modifiers that some antimatter lists (pack.rs gives each a bit, at most
// 32). Its penetration history (Renderer::child's `trans_hits`: the hits of the ancestors
// reached by transmission, with their side) is kept only as far as antimatter needs it:
// one signed 8-bit counter per antimatter that shades (a non-void first modifier, at most
// 4), front hits +1, back hits -1, over the modifiers of its clip list.
// Per modifier (section OFF_CLIP, two words): its clip bit (0: none) and the mask of
// the counters its hits count in. Antimatter material record: word 8 its clip mask,
// word 9 its counter (NONE: void first modifier), word 12 the GPU material it shades with.
// Items carry `clip` and `cnt` (the clip set and counters of the ray); nodes also
// `newc` (the set for transmitted children, Ray::newcset) and `amk` (counter mask of
// the hit's modifier). Without antimatter these stay 0.

/// Clip bit of modifier `m` (0: no antimatter lists it).
fn am_bit(m: u32) -> u32 {
//#if AMAT
    if (m != NONE) { return D[OFF_CLIP + 2u * m]; }
//#endif
    return 0u;
}

/// Counters that hits on modifier `m` count in.
fn am_mask(m: u32) -> u32 {
//#if AMAT
    if (m != NONE) { return D[OFF_CLIP + 2u * m + 1u]; }
//#endif
    return 0u;
}

/// One counter byte `k` moved by a hit on the front (+1) or back (-1), if `amk` has it.
fn am_byte(c: u32, k: u32, amk: u32, front: bool) -> u32 {
    if (((amk >> k) & 1u) == 0u) { return c; }
    let s = 8u * k;
    let v = (((c >> s) & 0xffu) + select(0xffu, 1u, front)) & 0xffu;
    return (c & ~(0xffu << s)) | (v << s);
}

/// The counters after a transmitted hit on a modifier of counter mask `amk` (straight-line).
fn am_count(c: u32, amk: u32, front: bool) -> u32 {
    if (amk == 0u) { return c; }
    return am_byte(am_byte(am_byte(am_byte(c, 0u, amk, front), 1u, amk, front), 2u, amk, front), 3u, amk, front);
}

/// Counter `k` is positive (`m_clip`'s `inside > 0`).
fn am_inside(c: u32, k: u32) -> bool {
    let v = (c >> (8u * k)) & 0xffu;
    return v >= 1u && v < 128u;
}

/// The clip set and counters of child `c` of node `r` with ray type `rt` (Ray::child_into
/// and Renderer::child): reflection-type children keep the node's set and history, others
/// take its new set (`newcset`) and add its hit.
fn am_carry(c: ptr<function, Item>, r: Node, rt: u32) {
    if ((rt & RAYREFL) != 0u) { (*c).clip = r.clip; (*c).cnt = r.cnt; return; }
    (*c).clip = r.newc;
    (*c).cnt = am_count(r.cnt, r.amk, r.rod > 0.0);
}

/// A node rebuilt from a queued item whose `clip`/`cnt` were set by `am_carry` for the
/// children it will make (hemisphere, transmitted glossy sample, mixture part).
fn am_node(r: ptr<function, Node>, it: Item) {
    (*r).clip = it.clip; (*r).newc = it.clip; (*r).cnt = it.cnt; (*r).amk = 0u;
}

//#if AMAT
/// The GPU material antimatter material `mi` shades a ray with counters `cnt` with
/// (m_clip: left from inside a clipped object), else NONE (it passes the ray).
fn am_shades(mi: u32, cnt: u32) -> u32 {
    let rec = OFF_MAT + 16u * mi;
    let k = D[rec + 9u];
    if (k != NONE && am_inside(cnt, k)) { return D[rec + 12u]; }
    return NONE;
}

/// antimatter (`m_clip`) for node `r` of GPU material `mi`: entering adds its clip list to
/// the children's set, leaving removes it; leaving a clipped object from the inside (its
/// counter positive) shades the flipped surface with the first modifier, whose GPU
/// material is returned. Otherwise the ray is transferred and NONE returned.
fn m_clip(r: ptr<function, Node>, mi: u32) -> u32 {
    let rec = OFF_MAT + 16u * mi;
    let mask = D[rec + 8u];
    if ((*r).rod > 0.0) { (*r).newc = (*r).clip | mask; } else { (*r).newc = (*r).clip & ~mask; }
    let k = D[rec + 9u];
    if (k != NONE && am_inside((*r).cnt, k)) {
        (*r).ron = -(*r).ron; (*r).rod = -(*r).rod; (*r).pert = -(*r).pert;
        return D[rec + 12u];
    }
    raytrans(*r);
    return NONE;
}
//#endif
