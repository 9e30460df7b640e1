//! Constraint rows and the constraint solver on the device.
//!
//! The model's constraint block (`layout::H_CON` points at it in `mi`)
//! holds what the kernels need, at offsets `K_*` relative to the block.

use mxt_sim::Model;

use crate::layout::Store;

/// Appends the constraint block of `m` to the store and returns its offset
/// in `mi`.
pub fn push_block(store: &mut Store, m: &Model) -> i32 {
    let _ = m;
    store.ints([0])
}
