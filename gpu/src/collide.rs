//! Collision on the device: geom frames and the narrow phase of every
//! candidate pair into a world's fixed contact slots (`layout::CON_*`).
//!
//! The model's collision block (`layout::H_COL` points at it in `mi`) holds
//! what the kernels need, at offsets `C_*` relative to the block.

use mxt_sim::Model;

use crate::layout::Store;

/// Appends the collision block of `m` to the store and returns its offset
/// in `mi`.
pub fn push_block(store: &mut Store, m: &Model) -> i32 {
    let _ = m;
    store.ints([0])
}
