//! OWNER: options helper (rtrace ray input/output formats). Pending.
