//! candela-io: picture files (Radiance RGBE, headers), rtrace ray input and
//! value output formats, views (rpict `-v*` options, view files, ray generation),
//! and tone-mapped PNG export.

pub mod ambfile;
pub mod flock;
pub mod header;
pub mod picture;
pub mod png;
pub mod rayio;
pub mod view;
