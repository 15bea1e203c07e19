//! candela-geom
