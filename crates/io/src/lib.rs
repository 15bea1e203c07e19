//! candela-io: picture files (Radiance RGBE, headers), rtrace ray input and
//! value output formats, views (rpict `-v*` options, view files, ray generation),
//! and tone-mapped PNG export.
//! OWNER: io helper.
