//! candela-geom: geometry flattened into plain arrays shared by the CPU and GPU
//! backends: analytic surface records, a BVH, instances and meshes stored once,
//! and nearest-hit queries with Radiance's rules.

pub mod bvh;
pub mod bvh4;
pub mod surface;
pub mod world;

pub use bvh::{Aabb, Bvh, BvhNode};
pub use surface::{SurfKind, Surface, FTINY, NONE};
pub use world::{Geometry, Hit, World, FLAG_MATERIAL, FLAG_TRANSPARENT};
