//! Tone-mapped PNG export (`candela topng in.hdr out.png [-e exposure|auto]`).
//!
//! Tone map (documented rule):
//! 1. Pixels are decoded as stored (no `EXPOSURE=` correction, as Radiance's
//!    `ra_*` converters do). XYZE pictures are converted to RGB with the
//!    matrix of Radiance's standard primaries (equal-energy white); RGBE
//!    pictures are used as they are.
//! 2. Exposure: a given multiplier `e`, or automatic: `e = 0.18 / Lavg`,
//!    `Lavg = exp(mean(ln(1e-9 + Y)))` with `Y = 0.265R + 0.670G + 0.065B`
//!    (Radiance's luminance weights), so the log-average maps to 18% grey.
//!    An all-black picture gets `e = 1`.
//! 3. Each channel `c·e` is clamped to [0,1], encoded with the sRGB transfer
//!    curve, and rounded to 8 bits. Output: 8-bit RGB PNG, same size.

use crate::picture::{read_picture_file, Picture};

/// Radiance's luminance weights for its standard RGB primaries.
const LUM: [f64; 3] = [0.265, 0.670, 0.065];

/// Parse a `-e` argument: `auto` → `None`; `+N`/`-N` → `2^N` (f-stops, as
/// `pfilt`/`ra_*` read a signed value); otherwise a positive multiplier.
pub fn parse_exposure(s: &str) -> Result<Option<f64>, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(None);
    }
    let v: f64 = s.trim().parse().map_err(|_| format!("bad exposure \"{s}\""))?;
    if !v.is_finite() {
        return Err(format!("bad exposure \"{s}\""));
    }
    if s.starts_with('+') || s.starts_with('-') {
        return Ok(Some(v.exp2()));
    }
    if v <= 0.0 {
        return Err(format!("bad exposure \"{s}\""));
    }
    Ok(Some(v))
}

/// sRGB transfer curve for a linear value in [0,1].
pub fn srgb_encode(v: f64) -> f64 {
    if v <= 0.0031308 {
        12.92 * v.max(0.0)
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// XYZ → RGB for Radiance's standard primaries (equal-energy white).
fn xyz_to_rgb_matrix() -> [[f64; 3]; 3] {
    let p = crate::header::STD_PRIMARIES;
    // columns: XYZ of each primary scaled so that R=G=B=1 gives the white
    let xyz = |x: f64, y: f64| [x / y, 1.0, (1.0 - x - y) / y];
    let (r, g, b, w) = (xyz(p[0], p[1]), xyz(p[2], p[3]), xyz(p[4], p[5]), xyz(p[6], p[7]));
    let m = [[r[0], g[0], b[0]], [r[1], g[1], b[1]], [r[2], g[2], b[2]]];
    let inv = invert3(&m);
    let s = mul3(&inv, &w);
    let ms = [[m[0][0] * s[0], m[0][1] * s[1], m[0][2] * s[2]], [m[1][0] * s[0], m[1][1] * s[1], m[1][2] * s[2]], [m[2][0] * s[0], m[2][1] * s[1], m[2][2] * s[2]]];
    invert3(&ms)
}

fn mul3(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

fn invert3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let d = 1.0 / det;
    [
        [(m[1][1] * m[2][2] - m[1][2] * m[2][1]) * d, (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * d, (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * d],
        [(m[1][2] * m[2][0] - m[1][0] * m[2][2]) * d, (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * d, (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * d],
        [(m[1][0] * m[2][1] - m[1][1] * m[2][0]) * d, (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * d, (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * d],
    ]
}

/// Linear RGB of a picture (XYZE converted), standard pixel order.
pub fn picture_linear_rgb(p: &Picture) -> Vec<[f64; 3]> {
    let rgb = p.rgb();
    if p.is_xyz() {
        let m = xyz_to_rgb_matrix();
        rgb.iter().map(|c| mul3(&m, &[c[0] as f64, c[1] as f64, c[2] as f64])).collect()
    } else {
        rgb.iter().map(|c| [c[0] as f64, c[1] as f64, c[2] as f64]).collect()
    }
}

/// Automatic exposure of the module rule: `0.18 / log-average luminance`.
pub fn auto_exposure(rgb: &[[f64; 3]]) -> f64 {
    if rgb.is_empty() {
        return 1.0;
    }
    let mut sum = 0.0;
    let mut any = false;
    for c in rgb {
        let y = (LUM[0] * c[0] + LUM[1] * c[1] + LUM[2] * c[2]).max(0.0);
        if y > 0.0 {
            any = true;
        }
        sum += (1e-9 + y).ln();
    }
    if !any {
        return 1.0;
    }
    let lavg = (sum / rgb.len() as f64).exp();
    0.18 / lavg
}

/// Tone-map linear RGB pixels to 8-bit sRGB bytes (3 per pixel).
pub fn tone_map(rgb: &[[f64; 3]], exposure: f64) -> Vec<u8> {
    let mut out = Vec::with_capacity(rgb.len() * 3);
    for c in rgb {
        for &v in c {
            let v = (v * exposure).clamp(0.0, 1.0);
            let v = if v.is_nan() { 0.0 } else { v };
            out.push((srgb_encode(v) * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

/// Convert a Radiance picture to a tone-mapped PNG (see the module rule);
/// `exposure` `None` = automatic, `Some(m)` = multiplier `m`.
pub fn hdr_to_png(in_path: &str, out_path: &str, exposure: Option<f64>) -> Result<(), String> {
    let pic = read_picture_file(in_path)?;
    let rgb = picture_linear_rgb(&pic);
    let e = exposure.unwrap_or_else(|| auto_exposure(&rgb));
    let bytes = tone_map(&rgb, e);
    let w = u32::try_from(pic.width).map_err(|_| "picture too wide".to_string())?;
    let h = u32::try_from(pic.height).map_err(|_| "picture too tall".to_string())?;
    let f = std::fs::File::create(out_path).map_err(|e| format!("cannot create \"{out_path}\": {e}"))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut wr = enc.write_header().map_err(|e| format!("PNG error: {e}"))?;
    wr.write_image_data(&bytes).map_err(|e| format!("PNG error: {e}"))?;
    wr.finish().map_err(|e| format!("PNG error: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposure_args() {
        assert_eq!(parse_exposure("auto").unwrap(), None);
        assert_eq!(parse_exposure("+2").unwrap(), Some(4.0));
        assert_eq!(parse_exposure("-1").unwrap(), Some(0.5));
        assert_eq!(parse_exposure("0.5").unwrap(), Some(0.5));
        assert!(parse_exposure("x").is_err());
        assert!(parse_exposure("0").is_err());
    }

    #[test]
    fn tone() {
        let px = vec![[0.5, 0.5, 0.5]; 4];
        let e = auto_exposure(&px);
        assert!((e - 0.36).abs() < 1e-6);
        let b = tone_map(&px, e);
        // 0.18 linear -> sRGB ~ 0.4613 -> 118
        assert_eq!(b[0], 118);
        assert_eq!(tone_map(&[[10.0, -1.0, f64::NAN]], 1.0), vec![255, 0, 0]);
        let m = xyz_to_rgb_matrix();
        let w = mul3(&m, &[1.0, 1.0, 1.0]);
        assert!(w.iter().all(|v| (v - 1.0).abs() < 1e-9));
    }
}
