//! Data files for the `*data` primitive types (Radiance `src/common/data.c`).
