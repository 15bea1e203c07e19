//#if CALPAT
// ---------------------------------------------------------------- the modifier chain, text patterns
// Pattern record word 7 (pack.rs PK_*): what raytexture does with a record.
const PK_FUNC: u32 = 0u;   // brightfunc, colorfunc, brightdata, colordata, colorpict: pc *= pattern
const PK_TEX: u32 = 1u;    // texfunc: pert += texture
const PK_TEXT: u32 = 2u;   // brighttext, colortext: pc *= text_pattern

//#if CHAIN
/// `raytexture` for a material whose chain has several patterns and textures (trace.rs
/// `rayshade`'s walk to the material, then `raytexture`'s from it): material record word
/// 1 is the first of its pattern records, word 3 their number, in the CPU's order; each
/// pattern multiplies the factor (pcol), each texture adds its perturbation (pert). One
/// loop, so the generated functions are compiled once per call site of `raytexture`.
fn pat_chain(mi: u32, r: Node) -> Tex {
    var t = Tex(vec3f(1.0), vec3f(0.0));
    let p0 = D[OFF_MAT + 16u * mi + 1u];
    let np = D[OFF_MAT + 16u * mi + 3u];
    for (var k = 0u; k < np; k++) {
        work++;
        let pi = p0 + k;
        let kind = D[OFF_PAT + PATW * pi + 7u];
        if (kind == PK_TEX) {
//#if TEX
            t.pert += texture(pi, r);
//#endif
        } else if (kind == PK_TEXT) {
//#if PTEXT
            t.pc *= text_pattern(pi, r);
//#endif
        } else {
            t.pc *= pattern(pi, r);
        }
    }
    return t;
}
//#endif

//#if PTEXT
/// brighttext/colortext (p_text.rs `p_text`): the foreground factor where the hit point
/// (in the instance's local frame for a hit inside an instance, as the CPU's
/// `xf.inverse().point(rop)`) lies on a glyph, else the background factor. Record
/// layout: pack.rs `text_pattern`.
fn text_pattern(pi: u32, r: Node) -> vec3f {
    let b = OFF_PAT + PATW * pi;
    var v = r.rop - dv3(b + 8u);
//#if INST
    if (r.inst != NONE) { v = xf_point(OFF_INST + 28u * r.inst, r.rop) - dv3(b + 11u); }
//#endif
    if (ptext_inside(b, v)) { return dv3(b + 22u); }
    return dv3(b + 25u);
}

/// `Text::inside` (ptext_inside) for `v` = point - anchor: the line and the character under the point,
/// then `inglyph` (glyph coordinates 0..255).
fn ptext_inside(b: u32, v: vec3f) -> bool {
    let x = dot(v, dv3(b + 14u)) * df(b + 21u);
    let y = dot(v, dv3(b + 17u));
    if (!(x >= 0.0 && y >= 0.0) || cal_bad(x) || cal_bad(y)) { return false; }
    if (y >= f32(D[b + 30u])) { return false; }
    let li = u32(y);
    let lb = OFF_PARG + D[b + 28u] + 3u * li;
    if (x >= f32(bitcast<i32>(D[lb]))) { return false; }
    let h0 = i32(x);
    let xf = x - f32(h0);
    let yg = (f32(li + 1u) - y) * 255.0;
    let nc = D[lb + 1u];
    let cb = OFF_PARG + D[lb + 2u];
    let fnt = OFF_PARG + D[b + 29u];
    var h = h0;
    for (var i = 0u; i < nc; i++) {
        work++;
        h -= bitcast<i32>(D[cb + 2u * i]);
        if (h < 0) { break; }
        if (h < 255 && ptext_glyph(fnt + 3u * D[cb + 2u * i + 1u], f32(h) + xf, yg)) { return true; }
    }
    return false;
}

/// p_text.rs `inglyph`: is (x, y) inside glyph record `g` (odd crossing count)?
fn ptext_glyph(g: u32, x: f32, y: f32) -> bool {
    let e = D[g];
    let left = i32(e & 255u); let right = i32((e >> 8u) & 255u);
    let top = i32((e >> 16u) & 255u); let bottom = i32(e >> 24u);
    let xi = i32(x); let yi = i32(y);
    if (left > xi || right <= xi || bottom > yi || top <= yi) { return false; }
    let xlb = (xi << 1u) | 1; let ylb = (yi << 1u) | 1;
    let n = D[g + 1u];
    if (n == 0u) { return false; }
    let vb = OFF_PARG + D[g + 2u];
    var ncross = 0u;
    var p0 = D[vb + n - 1u];
    for (var k = 0u; k < n; k++) {
        work++;
        let p1 = D[vb + k];
        let x0 = i32(p0 & 255u); let y0 = i32(p0 >> 8u);
        let x1 = i32(p1 & 255u); let y1 = i32(p1 >> 8u);
        if (((y0 << 1u) > ylb) != ((y1 << 1u) > ylb)) {
            let tv = select(0u, 1u, (x0 << 1u) > xlb) | select(0u, 2u, (x1 << 1u) > xlb);
            if (tv == 3u) {
                ncross++;
            } else if (tv != 0u) {
                let a = y1 > y0;
                let c = (f32(y0) - y) * (f32(x1) - x) > (f32(x0) - x) * (f32(y1) - y);
                if (a != c) { ncross++; }
            }
        }
        p0 = p1;
    }
    return (ncross & 1u) == 1u;
}
//#endif
//#endif
