//! OWNER: io helper (pictures/views). Pending.
