//! candela-io
