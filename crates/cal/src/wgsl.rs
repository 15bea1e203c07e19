//! WGSL code generation (not yet implemented).
