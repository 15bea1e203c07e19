//! OWNER: options helper. The option table for rtrace and rpict. Pending.
