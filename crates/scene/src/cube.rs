//! The scene cube oconv would choose for a bounding box, so that a scene read
//! from `.rad` files gets the same cube (and so the same `-ar` radii) as its octree.
//! OWNER: scene-formats helper (stub; implementation pending).

use crate::Cube;

/// oconv's default cube around the bounding box `[min, max]`.
pub fn oconv_cube(_min: [f64; 3], _max: [f64; 3]) -> Cube { todo!("oconv_cube") }
