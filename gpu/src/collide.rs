//! Collision on the device: geom frames and the narrow phase of every
//! candidate pair into a world's fixed contact slots (`layout::CON_*`).
//!
//! The model's collision block (`layout::H_COL` points at it in `mi`) holds
//! what the kernels need, at offsets `C_*` relative to the block.

use cubecl::prelude::*;
use mxt_sim::Model;

use crate::layout::Store;

/// Appends the collision block of `m` to the store and returns its offset
/// in `mi`.
pub fn push_block(store: &mut Store, m: &Model) -> i32 {
    let _ = m;
    store.ints([0])
}

/// Collision of one world (placeholder until the narrow phase lands: no
/// contacts).
#[cube]
pub fn collision(mi: &Array<i32>, mf: &Array<f32>, d: &mut Array<f32>, h: usize, b: usize) {
    let _ = mf[0];
    let o = crate::kernel::dadr(mi, h, b, crate::layout::D_NCON);
    d[o] = 0.0;
    d[o + 1] = 0.0;
}
