//! candela-gpu: the GPU backend of Candela on wgpu compute shaders (WGSL).
//!
//! * [`device`]: adapter selection (hardware GPU, or Mesa's lavapipe when a
//!   software adapter is allowed) with errors that say why.
//! * [`pack`]: the flattened [`candela_geom::World`] converted to f32 buffers
//!   relative to the scene cube centre (origin rebasing), plus materials,
//!   patterns and light sources; unsupported features are reported.
//! * [`shader`]: the WGSL megakernel template specialised to the surface kinds,
//!   materials and sky functions present in the scene.
//! * [`backend`]: [`GpuBackend`], a [`candela_render::Backend`], and
//!   [`GpuIntersector`] for hit-distance checks against `World::intersect`.
//! * [`multi`]: [`MultiBackend`], several devices (each with the whole scene)
//!   as one backend: batches cut into chunks, handed out dynamically, merged in order.
//! * [`rng`]: the host half of the counter-based random streams (the GPU
//!   continues the same PCG32 stream as `candela_render::rng::Rng`).
//!
//! See docs/gpu.md for the data layout and the design decisions.

pub mod backend;
pub mod device;
pub mod multi;
pub mod pack;
pub mod rng;
pub mod shader;

pub use backend::{BenchMode, BenchResult, GpuBackend, GpuIntersector};
pub use device::{AdapterPolicy, GpuContext};
pub use multi::MultiBackend;

/// Why the GPU backend cannot be used or failed.
#[derive(Debug, Clone)]
pub enum GpuError {
    /// No usable adapter (no Vulkan driver, or only a software one when a hardware GPU is required).
    NoAdapter(String),
    /// The device could not be created.
    Device(String),
    /// The scene uses something the GPU kernels do not implement.
    Unsupported(String),
    /// Kernel compilation or pipeline creation failed.
    Shader(String),
    /// A dispatch or read-back failed.
    Runtime(String),
}

impl std::fmt::Display for GpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GpuError::NoAdapter(s) => write!(f, "no usable GPU: {s}"),
            GpuError::Device(s) => write!(f, "GPU device: {s}"),
            GpuError::Unsupported(s) => write!(f, "not supported on the GPU: {s}"),
            GpuError::Shader(s) => write!(f, "GPU kernel: {s}"),
            GpuError::Runtime(s) => write!(f, "GPU run: {s}"),
        }
    }
}

impl std::error::Error for GpuError {}
