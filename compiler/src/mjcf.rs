//! MJCF reading and writing.
