//! MuJoCo's compiled quantities computed from the scene: body mass, inertia,
//! ipos, iquat; resolved geom frames and sizes; qpos0. The simulator and the
//! MTG read these, so mxt needs no MuJoCo at run time.
//!
//! API (implemented by the MJCF work; other modules code against it):
//! `compile(&Scene) -> Result<Compiled>`.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::scene::{Quat, Scene, Vec3};

/// Compiled inertial properties of one body (MuJoCo's body_mass, body_ipos,
/// body_iquat, body_inertia).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompiledBody {
    pub mass: f64,
    pub ipos: Vec3,
    pub iquat: Quat,
    pub inertia: Vec3,
}

/// A geom's compiled frame and size (MuJoCo's geom_pos, geom_quat, geom_size)
/// after `fromto` is resolved, and its mass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompiledGeom {
    pub pos: Vec3,
    pub quat: Quat,
    pub size: Vec3,
    pub mass: f64,
}

/// Everything `compile` derives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Compiled {
    /// One per scene body (index 0 = world, all zeros).
    pub bodies: Vec<CompiledBody>,
    /// Per body, one per geom in declaration order.
    pub geoms: Vec<Vec<CompiledGeom>>,
    /// MuJoCo's qpos0 (nq).
    pub qpos0: Vec<f64>,
}

/// Computes the compiled quantities exactly as MuJoCo's compiler does.
pub fn compile(scene: &Scene) -> Result<Compiled> {
    Err(Error::invalid(&scene.model, "compiled::compile is not implemented yet"))
}
