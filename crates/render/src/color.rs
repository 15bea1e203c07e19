//! RGB colour helpers (Radiance's `bright`, `intens`, `mean`). Colours are `DVec3`.

use glam::DVec3;

/// An RGB colour (W/sr/m² per channel for radiance).
pub type Color = DVec3;

/// Radiance's brightness weights (`pbright` for RGB sampling).
pub const BRIGHT_W: DVec3 = DVec3::new(0.265074126, 0.670114631, 0.064811243);

/// Photopic brightness.
#[inline]
pub fn bright(c: Color) -> f64 { c.dot(BRIGHT_W) }
/// Largest channel (`sintens`).
#[inline]
pub fn intens(c: Color) -> f64 { c.max_element() }
/// Channel mean.
#[inline]
pub fn mean(c: Color) -> f64 { (c.x + c.y + c.z) / 3.0 }
/// Black.
pub const BLACK: Color = DVec3::ZERO;
/// White.
pub const WHITE: Color = DVec3::ONE;
