//! candela-render: the CPU renderer (Radiance's ray tree, materials, sources,
//! ambient calculation) and the backend trait every renderer implements.

pub mod params;
pub use params::{ColorSpace, RenderParams};
