//! candela-gpu
