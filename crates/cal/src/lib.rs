//! candela-cal
