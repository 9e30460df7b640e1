//! mxt-sim: MuJoCo-compatible dynamics.
