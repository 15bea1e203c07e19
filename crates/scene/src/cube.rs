//! The scene cube oconv would choose for a bounding box, so that a scene read
//! from `.rad` files gets the same cube (and so the same `-ar` radii) as its octree.
//!
//! `oconv.c`: the bounding box is widened by `OMARGIN` (10·FTINY = 1e-5) on
//! every side; the cube size is the largest widened extent and the cube is
//! centred on the widened box. `writeoct.c` stores the four numbers with
//! `%.12g`, and readers parse them back, so [`oconv_cube`] rounds them the
//! same way: the result equals what `read_octree` returns for oconv's octree.

use crate::{Cube, Xform};

/// oconv's margin around the scene bounding box (`OMARGIN` = 10·FTINY).
pub const OMARGIN: f64 = 10.0 * 1e-6;

/// Round to 12 significant digits, as `printf("%.12g")` followed by `atof` does.
pub fn round_g12(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 { return x; }
    format!("{x:.11e}").parse().unwrap_or(x)
}

/// oconv's default cube around the bounding box `[min, max]`.
///
/// An empty box (`min[0] > max[0]`, e.g. a scene with no geometry) gives
/// oconv's cube of size 0 at the origin.
pub fn oconv_cube(min: [f64; 3], max: [f64; 3]) -> Cube {
    let unrounded = oconv_cube_exact(min, max);
    Cube { org: unrounded.org.map(round_g12), size: round_g12(unrounded.size) }
}

/// oconv's cube before the `%.12g` rounding of the octree file.
pub fn oconv_cube_exact(min: [f64; 3], max: [f64; 3]) -> Cube {
    if min[0] > max[0] {
        return Cube { org: [0.0; 3], size: 0.0 };
    }
    let lo = min.map(|v| v - OMARGIN);
    let hi = max.map(|v| v + OMARGIN);
    let mut size = 0.0;
    for i in 0..3 {
        if hi[i] - lo[i] > size { size = hi[i] - lo[i]; }
    }
    Cube { org: [0, 1, 2].map(|i| (hi[i] + lo[i] - size) * 0.5), size }
}

/// The cube oconv uses with `-b xmin ymin zmin size` (margin added, then rounded).
pub fn oconv_cube_given(org: [f64; 3], size: f64) -> Cube {
    Cube { org: org.map(|v| round_g12(v - OMARGIN)), size: round_g12(size + 2.0 * OMARGIN) }
}

/// Grow `[min, max]` to hold the eight corners of `cube` after transform `x`,
/// as oconv's `add2bbox` does for instances and meshes.
pub fn add_cube_bbox(cube: &Cube, x: &Xform, min: &mut [f64; 3], max: &mut [f64; 3]) {
    for j in 0..8 {
        let mut v = cube.org;
        for (i, c) in v.iter_mut().enumerate() {
            if j & (1 << i) != 0 { *c += cube.size; }
        }
        let p = x.point(v);
        for i in 0..3 {
            if p[i] < min[i] { min[i] = p[i]; }
            if p[i] > max[i] { max[i] = p[i]; }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_box() {
        let c = oconv_cube([-0.5; 3], [0.5; 3]);
        assert_eq!(c, Cube { org: [-0.50001; 3], size: 1.00002 });
        let c = oconv_cube([0.0, 0.0, 0.0], [4.0, 2.0, 1.0]);
        assert_eq!(c.size, 4.00002);
        assert_eq!(&c.org[1..], &[-1.00001, -1.50001]);
        assert!((c.org[0] + 1e-5).abs() < 1e-15);
        assert_eq!(oconv_cube([1.0; 3], [-1.0; 3]).size, 0.0);
    }
}
