//#if MIRROR
// ---------------------------------------------------------------- mirror (m_mirror.rs) and virtual sources
// Material record: colour 4..6, flags word 2 (bit 0 alternate void, bit 1 alternate
// material, bit 2 that material is transparent), word 12 the alternate's GPU material.
// On the ray tree the GPU never aims a ray at a source (its shadow rays live in
// `shadow_trans`), so `r.rsrc < 0` there: the alternate material takes rays that do not
// risk counting a source twice, the others are reflected.

/// The material a mirror hit is shaded with (`m_mirror`'s substitute test): `mi` itself,
/// its alternate, or NONE where the ray was passed on (a void alternate).
fn mirror_alt(r: Node, mi: u32) -> u32 {
    let fl = D[OFF_MAT + 16u * mi + 2u];
    if ((fl & 3u) == 0u) { return mi; }
    let pass_ok = r.rod < 0.0 || (r.crtype & (AMBIENT | SPECULAR)) == 0u;
    if ((fl & 1u) != 0u) {
        if (pass_ok) { raytrans(r); return NONE; }
        return mi;
    }
    if (pass_ok || (fl & 4u) != 0u) { return D[OFF_MAT + 16u * mi + 12u]; }
    return mi;
}

/// mirror (`m_mirror`, a ray not aimed at a source): the reflected ray, perturbed by a
/// texture except for ambient rays; `pc` the pattern factor.
fn m_mirror(r: Node, mi: u32, pc: vec3f) {
    if (r.rod < 0.0) {
        if ((P.flags & 2u) == 0u) { raytrans(r); }
        return;
    }
    var c = rayorigin(r, REFLECTED, mcol(mi) * pc, true);
    if (c.weight <= 0.0) { return; }
    var d = r.dir + r.ron * (2.0 * r.rod);
    var rpure = true;
    if ((r.crtype & AMBIENT) == 0u && dot(r.pert, r.pert) > FTINY * FTINY) {
        let pn = raynormal(r);
        let dp = r.dir + pn.xyz * (2.0 * pn.w);
        if (dot(dp, r.ron) > FTINY) { d = dp; }
        rpure = false;
    }
    c.dir = normalize(d);
    c.dn = dn_child(r, select(REL_MIRROR, REL_MIRROR_EXT, rpure && r.flat));
    push(c);
}
//#endif

//#if VIRTUAL
// A virtual source (SVIRTUAL, source.rs `make_vsrc`) is a source seen in a mirror: its
// record's surface and object are the mirror's, word 3 the mirror's GPU material and word
// 33 the source it relays (`vnext`: the real source or, with -dr > 1, another virtual one).

/// Follow a source's virtual chain for the potential (`srcvalue` of a virtual source: the
/// mirror's surface alone, `m_mirror` aimed at it, the reflected ray aimed at `vnext`):
/// `st` = (origin, direction, virtual source) on entry, the point and direction on the
/// mirror and the real source on return; the mirrors' colours multiply `mc`. False if the
/// chain misses a mirror or meets its back.
fn virtual_chain(st: ptr<function, array<vec4f, 2>>, sn: ptr<function, u32>, mc: ptr<function, vec3f>) -> bool {
    for (var k = 0; k < 8; k++) {
        work++;
        let b = sb(*sn);
        if ((D[b] & SVIRTUAL) == 0u) { return true; }
        let org = (*st)[0].xyz; let dir = (*st)[1].xyz;
        let h = hit_prim(D[b + 2u], org, dir, FHUGE, P.eps);
        if (!h.ok) { return false; }
        let rod = -dot(dir, h.n);
        if (rod < 0.0) { return false; }   // the back of a mirror is black
        *mc *= mcol(D[b + 3u]);
        (*st)[0] = vec4f(org + dir * h.t, (*st)[0].w + h.t);
        (*st)[1] = vec4f(normalize(dir + h.n * (2.0 * rod)), 0.0);
        *sn = D[b + 33u];
    }
    return false;
}
//#endif
