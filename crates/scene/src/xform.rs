//! Radiance transforms (`xf.c`): `-t -rx -ry -rz -s -mx -my -mz -i`, row-vector
//! convention `p' = p·M`, with the overall scale tracked for distances.
//! OWNER: scene-formats helper (stub signatures; implementation pending).

/// A transform: 4x4 matrix (row-vector convention, translation in row 3) and its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Xform {
    pub m: [[f64; 4]; 4],
    pub sca: f64,
}

impl Xform {
    /// The identity.
    pub fn identity() -> Self {
        Xform { m: [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]], sca: 1.0 }
    }
    /// Parse transform words (`-t 1 2 3 -rz 90 ...`) as Radiance's `xf()` does.
    /// Returns the transform and the number of words used (parsing stops at the
    /// first word that is not a transform option).
    pub fn parse(_args: &[&str]) -> Result<(Xform, usize), String> { todo!("xform parse") }
    /// The inverse transform (Radiance's `invxf`).
    pub fn inverse(&self) -> Xform { todo!("xform inverse") }
    /// `self` followed by `then`.
    pub fn then(&self, _then: &Xform) -> Xform { todo!("xform compose") }
    /// Transform a point.
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [0, 1, 2].map(|j| p[0] * m[0][j] + p[1] * m[1][j] + p[2] * m[2][j] + m[3][j])
    }
    /// Transform a direction (no translation; length scales by `sca`).
    pub fn vector(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [0, 1, 2].map(|j| v[0] * m[0][j] + v[1] * m[1][j] + v[2] * m[2][j])
    }
}
