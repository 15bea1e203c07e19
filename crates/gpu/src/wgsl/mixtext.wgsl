//#if TEXT
// ---------------------------------------------------------------- mixtext (p_text.rs `p_text`, `Text::inside`)
// Material record (pack/brdf.rs): fore part 12, back part 13 (GPU materials, NONE =
// void: the ray goes on, shadow rays too), text block 14 (in the OFF_PARG section;
// layout in pack/brdf.rs). The chosen part is shaded as an IT_SHADE item with the
// node's own weight (mixture.wgsl `push_shade`); `shadow_trans` takes the part's
// material in place of the mixtext.
const M_MIXTEXT: u32 = 11u;

/// Is (x, y) (glyph coordinates, 0..255) inside glyph `c` of the font at `fbase` (`inglyph`)?
fn inglyph(x: f32, y: f32, fbase: u32, c: u32) -> bool {
    let gb = fbase + 3u * c;
    let e = D[gb];
    let xlb0 = i32(x);
    let ylb0 = i32(y);
    if (i32(e & 255u) > xlb0 || i32((e >> 8u) & 255u) <= xlb0 || i32(e >> 24u) > ylb0 || i32((e >> 16u) & 255u) <= ylb0) { return false; }
    let n = D[gb + 1u];
    if (n == 0u) { return false; }
    let xlb = (xlb0 << 1u) | 1;
    let ylb = (ylb0 << 1u) | 1;
    let vb = OFF_PARG + D[gb + 2u];
    var p0 = D[vb + n - 1u];
    var nc = 0u;
    for (var k = 0u; k < n; k++) {
        work++;
        let p1 = D[vb + k];
        let x0 = i32(p0 & 255u); let y0 = i32((p0 >> 8u) & 255u);
        let x1 = i32(p1 & 255u); let y1 = i32((p1 >> 8u) & 255u);
        if (((y0 << 1u) > ylb) != ((y1 << 1u) > ylb)) {
            let tv = select(0u, 1u, (x0 << 1u) > xlb) | select(0u, 2u, (x1 << 1u) > xlb);
            if (tv == 3u) {
                nc++;
            } else if (tv != 0u) {
                let a = y1 > y0;
                let bb = (f32(y0) - y) * (f32(x1) - x) > (f32(x0) - x) * (f32(y1) - y);
                if (a != bb) { nc++; }
            }
        }
        p0 = p1;
    }
    return (nc & 1u) == 1u;
}

/// Is point `pt` on a glyph of the text block at `tb` (`Text::inside`)? `local`: `pt`
/// is in an instance's frame (else rebased world coordinates).
fn intext(tb: u32, pt: vec3f, local: bool) -> bool {
    let b = OFF_PARG + tb;
    let v = pt - select(dv3(b), dv3(b + 3u), local);
    let x = dot(v, dv3(b + 6u)) * df(b + 12u);
    let y = dot(v, dv3(b + 9u));
    if (!(x >= 0.0 && y >= 0.0) || x > 1e9 || y > 1e9) { return false; }
    let h0 = i32(x);
    let li = i32(y);
    let xf = x - f32(h0);
    let yg = (f32(li + 1) - y) * 255.0;
    if (u32(li) >= D[b + 13u]) { return false; }
    let lb = b + 16u + 3u * u32(li);
    if (h0 >= bitcast<i32>(D[lb])) { return false; }
    let n = D[lb + 1u];
    let cb = OFF_PARG + D[lb + 2u];
    let fbase = OFF_PARG + D[b + 14u];
    var h = h0;
    for (var i = 0u; i < n; i++) {
        work++;
        h -= bitcast<i32>(D[cb + 2u * i]);
        if (h < 0) { break; }
        if (h < 255 && inglyph(f32(h) + xf, yg, fbase, D[cb + 2u * i + 1u])) { return true; }
    }
    return false;
}

/// The part of mixtext `mi` at point `p` (rebased world) of a hit in instance `inst`.
fn mixtext_part(mi: u32, p: vec3f, inst: u32) -> u32 {
    var pt = p;
    var local = false;
//#if INST
    if (inst != NONE) { pt = xf_point(OFF_INST + 28u * inst, p); local = true; }
//#endif
    let fg = intext(D[OFF_MAT + 16u * mi + 14u], pt, local);
    return D[OFF_MAT + 16u * mi + select(13u, 12u, fg)];
}

/// mixtext at node `r`: shade it with the part chosen by the text (`p_text`, Mix arm).
fn raymixtext(r: Node, mi: u32) {
    push_shade(r, mixtext_part(mi, r.rop, r.inst), 1.0);
}
//#endif
