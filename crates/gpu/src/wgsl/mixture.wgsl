//#if SHADE
// ---------------------------------------------------------------- mixfunc (trace.rs `raymixture`)
// Material record: fore part 12, back part 13 (GPU materials of their own chains),
// coefficient function record 14 (generated `mix_value`). The parts cannot be shaded
// by a call (WGSL has no recursion): each is an IT_SHADE item carrying the node,
// its weight and coefficient scaled by coef (fore) or 1 - coef (back). The back part
// is pushed first, so the fore part and its whole subtree come first, as the CPU
// shades them. Both parts block shadow rays (pack.rs refuses other parts). A texture
// before the mixture (pattern of its record) perturbs both parts: the items carry pert.

/// Queue the shading of node `r` by GPU material `mi` with weight and coefficient
/// scaled by `f` (a mixture's part).
fn push_shade(r: Node, mi: u32, f: f32) {
    var it: Item;
    it.kind = IT_SHADE;
    it.org = r.rop; it.dir = r.dir; it.va = r.ron; it.alpha2 = r.rod; it.prot = r.rot;
    it.weight = r.weight * f; it.cp = r.cp * f;
    it.rlvl = r.rlvl; it.crtype = r.crtype; it.rmax = r.rmax; it.cext = r.cext; it.amb_depth = r.amb_depth;
    it.dn = r.dn;
    it.dist_before = r.dist_before; it.vb = vec3f(r.sdb, 0.0, 0.0); it.vd = r.pert;
    it.skip = r.surf; it.skip_inst = r.inst; it.n = r.kind | select(0u, 256u, r.flat) | select(0u, 512u, r.smoothed); it.k = mi;
    it.vc = r.org; it.roul = 0u;
    it.clip = r.clip; it.cnt = r.cnt; it.n |= r.amk << 16u;   // antimatter.wgsl (the node's set is its new set)
    push(it);
}

/// Pop a mixture's part (or -I's irradiance surface): rebuild the node, to be shaded
/// (`rayshade` of the part's chain) by the render loop.
fn shade_step(it: Item) -> Shade {
    var r: Node;
    r.org = it.vc; r.dir = it.dir; r.rop = it.org; r.ron = it.va; r.rod = it.alpha2; r.rot = it.prot;
    r.weight = it.weight; r.rlvl = it.rlvl; r.crtype = it.crtype; r.rmax = it.rmax; r.cext = it.cext;
    r.amb_depth = it.amb_depth; r.dist_before = it.dist_before; r.sdb = it.vb.x; r.pert = it.vd; r.cp = it.cp;
    r.surf = it.skip; r.inst = it.skip_inst; r.kind = it.n & 255u; r.flat = (it.n & 256u) != 0u; r.smoothed = (it.n & 512u) != 0u;
    r.clip = it.clip; r.newc = it.clip; r.cnt = it.cnt; r.amk = it.n >> 16u;
    r.dn = it.dn;
    var sh: Shade;
    sh.r = r; sh.mi = it.k; sh.go = true;
    return sh;
}

//#endif
//#if MIX
/// `raymixture` for mixture `mi` at node `r`: the coefficient (clamped to [0, 1]), then
/// the parts queued; an evaluation error continues the ray (the CPU: rayshade fails,
/// raycont transmits).
fn raymixture(r: Node, mi: u32) {
    let pi = D[OFF_MAT + 16u * mi + 14u];
    var env = ray_env(pi, r);
    let mv = mix_value(D[OFF_PAT + PATW * pi], &env);
    cal_depth(&env);
    if (mv.y == 0.0) { raytrans(r); return; }
    let coef = clamp(mv.x, 0.0, 1.0);
    if (coef < 1.0 - FTINY) { push_shade(r, D[OFF_MAT + 16u * mi + 13u], 1.0 - coef); }
    if (coef > FTINY) { push_shade(r, D[OFF_MAT + 16u * mi + 12u], coef); }
}
//#endif
