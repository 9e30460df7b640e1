//! The batched-physics interface ([`Physics`]) and its CPU implementation
//! ([`CpuPhysics`]), the one batcher of mxt.
//!
//! A batch holds many *worlds*, each a [`Data`] of its own [`Model`] (worlds
//! may share a model or have different ones: mixed morphologies in one
//! batch). Everything an environment runtime needs goes through the trait:
//! write controls or state of chosen worlds, step every world `n` times (or
//! run a control sequence), reset chosen worlds to their reference state,
//! recompute the kinematics of the current state, and read MuJoCo-named
//! arrays of every world into one flat array ([`Layout`] gives each world's
//! offset). Nothing is allocated per step. A GPU implementation keeps the same
//! arrays in device buffers (f32) and hands them on; the CPU implementation
//! steps the worlds with rayon on the current thread pool, f64, bit-identical
//! whatever the number of threads or the chunking.
//!
//! Every step is checked as MuJoCo's `mj_step` checks it: `mj_checkPos` and
//! `mj_checkVel` before `forward`, `mj_checkAcc` after it, and the state handed
//! out at the end of a call is checked the same way, so a reader never sees a
//! bad value. A value that is NaN or infinite or larger than [`MAX_VAL`] in
//! magnitude is *bad*; the world is then reset to its reference state (unless
//! the model disables `autoreset`), the step goes on from there as in MuJoCo,
//! and an [`Instability`] naming the world, its model, the time, the field and
//! its index is reported. Nothing bad is propagated silently.

use std::fmt;
use std::sync::Arc;

use rayon::prelude::*;

use crate::data::{Data, DataError};
use crate::forward::forward;
use crate::integrate::finish_step;
use crate::model::{disable, Model};

/// MuJoCo's `mjMAXVAL`: larger magnitudes count as divergence.
pub const MAX_VAL: f64 = 1e10;

/// A per-world array of the batch, by its MuJoCo name (`mjData` fields).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    /// Simulation time (1 per world).
    Time,
    /// `qpos` (nq); instabilities in it are MuJoCo's `mjWARN_BADQPOS`.
    Qpos,
    /// `qvel` (nv; `mjWARN_BADQVEL`).
    Qvel,
    /// `qacc` (nv; `mjWARN_BADQACC`).
    Qacc,
    /// `ctrl` (nu).
    Ctrl,
    /// `qfrc_applied` (nv).
    QfrcApplied,
    /// `mocap_pos` (3 per mocap body).
    MocapPos,
    /// `mocap_quat` (4 per mocap body).
    MocapQuat,
    /// `xpos` (3 per body).
    Xpos,
    /// `xquat` (4 per body).
    Xquat,
    /// `xipos`: body centres of mass (3 per body).
    Xipos,
    /// `cvel`: com-based body velocities, angular then linear (6 per body).
    Cvel,
    /// `subtree_com` (3 per body).
    SubtreeCom,
}

impl Field {
    /// Every field, in declaration order.
    pub const ALL: [Field; 13] = [
        Field::Time,
        Field::Qpos,
        Field::Qvel,
        Field::Qacc,
        Field::Ctrl,
        Field::QfrcApplied,
        Field::MocapPos,
        Field::MocapQuat,
        Field::Xpos,
        Field::Xquat,
        Field::Xipos,
        Field::Cvel,
        Field::SubtreeCom,
    ];

    /// The MuJoCo name of the field.
    pub fn name(self) -> &'static str {
        match self {
            Field::Time => "time",
            Field::Qpos => "qpos",
            Field::Qvel => "qvel",
            Field::Qacc => "qacc",
            Field::Ctrl => "ctrl",
            Field::QfrcApplied => "qfrc_applied",
            Field::MocapPos => "mocap_pos",
            Field::MocapQuat => "mocap_quat",
            Field::Xpos => "xpos",
            Field::Xquat => "xquat",
            Field::Xipos => "xipos",
            Field::Cvel => "cvel",
            Field::SubtreeCom => "subtree_com",
        }
    }

    /// Numbers of this field in one world of model `m`.
    pub fn size(self, m: &Model) -> usize {
        match self {
            Field::Time => 1,
            Field::Qpos => m.nq,
            Field::Qvel | Field::Qacc | Field::QfrcApplied => m.nv,
            Field::Ctrl => m.nu,
            Field::MocapPos => 3 * m.nmocap,
            Field::MocapQuat => 4 * m.nmocap,
            Field::Xpos | Field::Xipos | Field::SubtreeCom => 3 * m.nbody,
            Field::Xquat => 4 * m.nbody,
            Field::Cvel => 6 * m.nbody,
        }
    }

    /// Whether the field is part of the state a caller may write (the rest
    /// are outputs of the stages).
    pub fn writable(self) -> bool {
        matches!(self, Field::Time | Field::Qpos | Field::Qvel | Field::Ctrl | Field::QfrcApplied | Field::MocapPos | Field::MocapQuat)
    }

    fn of(self, d: &Data) -> &[f64] {
        match self {
            Field::Time => std::slice::from_ref(&d.time),
            Field::Qpos => &d.qpos,
            Field::Qvel => &d.qvel,
            Field::Qacc => &d.qacc,
            Field::Ctrl => &d.ctrl,
            Field::QfrcApplied => &d.qfrc_applied,
            Field::MocapPos => &d.mocap_pos,
            Field::MocapQuat => &d.mocap_quat,
            Field::Xpos => &d.xpos,
            Field::Xquat => &d.xquat,
            Field::Xipos => &d.xipos,
            Field::Cvel => &d.cvel,
            Field::SubtreeCom => &d.subtree_com,
        }
    }

    fn of_mut(self, d: &mut Data) -> &mut [f64] {
        match self {
            Field::Time => std::slice::from_mut(&mut d.time),
            Field::Qpos => &mut d.qpos,
            Field::Qvel => &mut d.qvel,
            Field::Qacc => &mut d.qacc,
            Field::Ctrl => &mut d.ctrl,
            Field::QfrcApplied => &mut d.qfrc_applied,
            Field::MocapPos => &mut d.mocap_pos,
            Field::MocapQuat => &mut d.mocap_quat,
            Field::Xpos => &mut d.xpos,
            Field::Xquat => &mut d.xquat,
            Field::Xipos => &mut d.xipos,
            Field::Cvel => &mut d.cvel,
            Field::SubtreeCom => &mut d.subtree_com,
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A diverged world: the first bad value found in a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Instability {
    /// Index of the world in its batch (0 for [`step_checked`]).
    pub world: usize,
    /// The world's model name (`Model::name`; an environment's name).
    pub model: String,
    /// Simulation time when the bad value was seen (before the reset).
    pub time: f64,
    /// Which array held it: `qpos`, `qvel` or `qacc`.
    pub field: Field,
    /// Index in that array (a qpos address for `qpos`, a dof for `qvel`/`qacc`).
    pub index: usize,
    /// The bad value itself (NaN, infinite, or beyond [`MAX_VAL`]).
    pub value: f64,
}

impl fmt::Display for Instability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "environment {} ('{}'): simulation diverged at time {}: {}[{}] = {}",
            self.world, self.model, self.time, self.field, self.index, self.value
        )
    }
}

impl std::error::Error for Instability {}

/// A call on a batch that cannot be carried out (wrong lengths, unknown
/// worlds, read-only fields); the batch is left unchanged.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PhysicsError {
    #[error("physics batch: world {world} does not exist (the batch has {nworld})")]
    NoWorld { world: usize, nworld: usize },
    #[error("physics batch: {field}: expected {expected} numbers, got {got}")]
    Length { field: &'static str, expected: usize, got: usize },
    #[error("physics batch: {field} is computed by the stages and cannot be written")]
    ReadOnly { field: &'static str },
    /// The device running the batch failed (a GPU launch cut short, say);
    /// the batch's state is no longer trusted.
    #[error("physics batch: the device failed: {0}")]
    Device(String),
}

/// Where each world's slice of a flat batch array starts: for every
/// [`Field`], `nworld + 1` offsets (world `w` is `offsets[w]..offsets[w + 1]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    offsets: Vec<Vec<usize>>,
}

impl Layout {
    /// The layout of worlds of these models, in order.
    pub fn of_models<'a>(models: impl Iterator<Item = &'a Model> + Clone) -> Layout {
        let offsets = Field::ALL
            .iter()
            .map(|f| {
                let mut o = vec![0];
                for m in models.clone() {
                    o.push(o.last().copied().unwrap_or(0) + f.size(m));
                }
                o
            })
            .collect();
        Layout { offsets }
    }

    /// The `nworld + 1` offsets of `field`.
    pub fn offsets(&self, field: Field) -> &[usize] {
        &self.offsets[field as usize]
    }

    /// World `w`'s range in a flat array of `field`.
    pub fn range(&self, field: Field, w: usize) -> std::ops::Range<usize> {
        let o = self.offsets(field);
        o[w]..o[w + 1]
    }

    /// Length of a flat array of `field` over every world.
    pub fn len(&self, field: Field) -> usize {
        self.offsets(field).last().copied().unwrap_or(0)
    }

    /// Number of worlds.
    pub fn nworld(&self) -> usize {
        self.offsets[0].len() - 1
    }
}

/// Many worlds stepped together; see the module documentation.
///
/// Flat arrays hold every world's slice back to back, in world order, as
/// [`Physics::layout`] says. Calls that take `worlds` take values for those
/// worlds only, back to back in the order given.
pub trait Physics: Send {
    /// Number of worlds.
    fn nworld(&self) -> usize;

    /// The model of world `w` (the host copy; structure and parameters).
    fn model(&self, w: usize) -> &Model;

    /// Offsets of each world in flat arrays.
    fn layout(&self) -> &Layout;

    /// `n` checked steps of every world with the controls as they are.
    /// Returns every instability of the call, in world then step order.
    fn step(&mut self, n: usize) -> &[Instability];

    /// `n` checked steps of every world, with step `k`'s controls taken from
    /// `ctrl[k * L..(k + 1) * L]` (`L` = the flat length of `ctrl`), as
    /// MuJoCo's `rollout` takes a control sequence. Returns every instability.
    fn rollout(&mut self, ctrl: &[f64], n: usize) -> Result<&[Instability], PhysicsError>;

    /// Resets the chosen worlds to their reference state (`mj_resetData`:
    /// `qpos0`, zero velocity, controls, applied forces, time, warm start;
    /// mocap bodies at their model pose).
    fn reset(&mut self, worlds: &[usize]) -> Result<(), PhysicsError>;

    /// Writes a state field of the chosen worlds.
    fn write(&mut self, field: Field, worlds: &[usize], values: &[f64]) -> Result<(), PhysicsError>;

    /// Reads a field of every world into `out` (length `layout().len(field)`).
    fn read(&self, field: Field, out: &mut [f64]) -> Result<(), PhysicsError>;

    /// Position and velocity kinematics of the current state of every world
    /// (`mj_kinematics`, `mj_comPos`, `mj_comVel`): after it, `xpos`, `xquat`,
    /// `xipos`, `cvel` and `subtree_com` describe `qpos` and `qvel` as they are
    /// (after a step they describe the state the step started from, as in MuJoCo).
    fn kinematics(&mut self);

    /// Contacts of each world's last step (`ncon`), and those that did not fit
    /// the contact capacity, into `ncon` and `dropped` (one per world).
    fn contacts(&self, ncon: &mut [usize], dropped: &mut [usize]) -> Result<(), PhysicsError>;
}

/// MuJoCo's `mju_isBad`.
#[inline]
pub fn is_bad(x: f64) -> bool {
    x.is_nan() || !(-MAX_VAL..=MAX_VAL).contains(&x)
}

/// The first bad entry of `v`.
fn first_bad(v: &[f64]) -> Option<(usize, f64)> {
    v.iter().position(|&x| is_bad(x)).map(|i| (i, v[i]))
}

/// What `mj_resetData` does to the state the step reads: the reference pose,
/// zero velocity, controls, applied forces, time and warm start; mocap
/// bodies at their model pose. The one reset of mxt (batches, environments).
pub fn reset_data(m: &Model, d: &mut Data) {
    d.reset(m);
    d.qacc_warmstart.fill(0.0);
}

/// Resets to keyframe `key` (MuJoCo's `mj_resetDataKeyframe`): [`reset_data`],
/// then the key's time, qpos, qvel, act, ctrl and mocap poses. An index
/// beyond the model's keyframes is an error and leaves `d` as it was.
pub fn reset_data_keyframe(m: &Model, d: &mut Data, key: usize) -> mxt_scene::Result<()> {
    if key >= m.nkey {
        return Err(mxt_scene::Error::invalid(
            format!("model '{}'", m.name),
            format!("keyframe {key} does not exist (the model has {} keyframe(s))", m.nkey),
        ));
    }
    reset_data(m, d);
    d.time = m.key_time[key];
    d.qpos.copy_from_slice(&m.key_qpos[key * m.nq..(key + 1) * m.nq]);
    d.qvel.copy_from_slice(&m.key_qvel[key * m.nv..(key + 1) * m.nv]);
    d.ctrl.copy_from_slice(&m.key_ctrl[key * m.nu..(key + 1) * m.nu]);
    d.mocap_pos.copy_from_slice(&m.key_mpos[3 * key * m.nmocap..3 * (key + 1) * m.nmocap]);
    d.mocap_quat.copy_from_slice(&m.key_mquat[4 * key * m.nmocap..4 * (key + 1) * m.nmocap]);
    // `act` has no entries: mxt has no activations (na = 0).
    Ok(())
}

/// Checks one array as `mj_checkPos`/`mj_checkVel`/`mj_checkAcc` do: on the
/// first bad value, reset (unless autoreset is disabled) and report it.
fn check(m: &Model, d: &mut Data, field: Field, world: usize) -> Option<Instability> {
    let (index, value) = first_bad(field.of(d))?;
    let found = Instability { world, model: m.name.clone(), time: d.time, field, index, value };
    if !m.disabled(disable::AUTORESET) {
        reset_data(m, d);
    }
    Some(found)
}

/// `mj_checkPos` then `mj_checkVel`, pushing what they find.
fn check_state(m: &Model, d: &mut Data, world: usize, found: &mut Vec<Instability>) {
    for field in [Field::Qpos, Field::Qvel] {
        if let Some(v) = check(m, d, field, world) {
            found.push(v);
        }
    }
}

/// One checked step (MuJoCo's `mj_step` with its checks).
fn step_world(m: &Model, d: &mut Data, world: usize, found: &mut Vec<Instability>) {
    check_state(m, d, world, found);
    forward(m, d);
    if let Some(v) = check(m, d, Field::Qacc, world) {
        found.push(v);
        forward(m, d);
    }
    finish_step(m, d);
}

/// One step (`forward` + integrator) with MuJoCo's instability checks, for one
/// world outside a batch. On a bad `qpos`, `qvel` or `qacc` the state is reset
/// to the model's reference and the step continues from it (as `mj_step`
/// does); the first bad value is returned as the error, so a divergence is
/// never silent. Unlike a batch call, the state it leaves is not checked.
pub fn step_checked(m: &Model, d: &mut Data) -> Result<(), Instability> {
    let mut found = Vec::new();
    step_world(m, d, 0, &mut found);
    match found.into_iter().next() {
        None => Ok(()),
        Some(e) => Err(e),
    }
}

/// The CPU batch: one [`Data`] per world, f64, stepped with rayon over worlds
/// on the current thread pool (wrap calls in `ThreadPool::install` to choose
/// the pool). The worlds are independent, so results are bit-identical
/// whatever the number of threads or the chunking.
#[derive(Clone, Debug)]
pub struct CpuPhysics {
    models: Vec<Arc<Model>>,
    data: Vec<Data>,
    layout: Layout,
    /// Per world, the instabilities of the last call (kept to avoid allocating per step).
    found: Vec<Vec<Instability>>,
    /// The instabilities of the last call, in world order.
    warnings: Vec<Instability>,
    /// Worlds per rayon task; 0 chooses from the pool size.
    chunk: usize,
}

impl CpuPhysics {
    /// `n` worlds of one model, each at the model's reference state; an
    /// error naming the largest buffer when one world's `Data` is over the
    /// model's memory limit (`Data::try_new`).
    pub fn new(m: Arc<Model>, n: usize) -> Result<CpuPhysics, DataError> {
        CpuPhysics::from_models(vec![m; n])
    }

    /// One world per model (models may repeat, and differ: mixed batches).
    pub fn from_models(models: Vec<Arc<Model>>) -> Result<CpuPhysics, DataError> {
        let data = models.iter().map(|m| Data::try_new(m)).collect::<Result<Vec<_>, _>>()?;
        let layout = Layout::of_models(models.iter().map(|m| &**m));
        let n = models.len();
        Ok(CpuPhysics { models, data, layout, found: vec![Vec::new(); n], warnings: Vec::new(), chunk: 0 })
    }

    /// The shared model of world `w`.
    pub fn model_arc(&self, w: usize) -> &Arc<Model> {
        &self.models[w]
    }

    /// Every world's data, in order (the CPU batch's own access; a device
    /// batch has only [`Physics::read`]).
    pub fn data(&self) -> &[Data] {
        &self.data
    }

    /// Every world's data, writable (any field, not only those of [`Field`]).
    pub fn data_mut(&mut self) -> &mut [Data] {
        &mut self.data
    }

    /// Sets how many worlds one rayon task steps (0: about four tasks per
    /// thread of the current pool). Larger chunks cut scheduling costs for
    /// small models; results do not depend on it.
    pub fn set_chunk(&mut self, chunk: usize) {
        self.chunk = chunk;
    }

    /// The instabilities reported by the last step call, in world order.
    pub fn warnings(&self) -> &[Instability] {
        &self.warnings
    }

    /// `n` checked steps of every world, calling `before(world, k, data)`
    /// before step `k` of world `world` (to set `ctrl`, say). Each rayon task
    /// runs its worlds' `n` steps in one go, so there is one synchronisation per
    /// call. Returns every instability of the call, in world then step order.
    pub fn step_with<F>(&mut self, n: usize, before: F) -> &[Instability]
    where
        F: Fn(usize, usize, &mut Data) + Sync,
    {
        let chunk = if self.chunk > 0 { self.chunk } else { self.data.len().div_ceil(4 * rayon::current_num_threads()).max(1) };
        self.data.par_iter_mut().zip(self.models.par_iter()).zip(self.found.par_iter_mut()).enumerate().with_min_len(chunk).for_each(
            |(w, ((d, m), found))| {
                found.clear();
                for k in 0..n {
                    before(w, k, d);
                    step_world(m, d, w, found);
                }
                // The state handed out is checked as the next step would check it.
                if n > 0 {
                    check_state(m, d, w, found);
                }
            },
        );
        self.warnings.clear();
        for f in &self.found {
            self.warnings.extend_from_slice(f);
        }
        &self.warnings
    }

    fn check_worlds(&self, worlds: &[usize]) -> Result<(), PhysicsError> {
        match worlds.iter().find(|&&w| w >= self.data.len()) {
            Some(&world) => Err(PhysicsError::NoWorld { world, nworld: self.data.len() }),
            None => Ok(()),
        }
    }
}

impl Physics for CpuPhysics {
    fn nworld(&self) -> usize {
        self.data.len()
    }

    fn model(&self, w: usize) -> &Model {
        &self.models[w]
    }

    fn layout(&self) -> &Layout {
        &self.layout
    }

    fn step(&mut self, n: usize) -> &[Instability] {
        self.step_with(n, |_, _, _| {})
    }

    fn rollout(&mut self, ctrl: &[f64], n: usize) -> Result<&[Instability], PhysicsError> {
        let per_step = self.layout.len(Field::Ctrl);
        if ctrl.len() != n * per_step {
            return Err(PhysicsError::Length { field: "ctrl sequence", expected: n * per_step, got: ctrl.len() });
        }
        let offsets = self.layout.offsets(Field::Ctrl).to_vec();
        Ok(self.step_with(n, |w, k, d| {
            let at = k * per_step;
            d.ctrl.copy_from_slice(&ctrl[at + offsets[w]..at + offsets[w + 1]]);
        }))
    }

    fn reset(&mut self, worlds: &[usize]) -> Result<(), PhysicsError> {
        self.check_worlds(worlds)?;
        for &w in worlds {
            reset_data(&self.models[w], &mut self.data[w]);
        }
        Ok(())
    }

    fn write(&mut self, field: Field, worlds: &[usize], values: &[f64]) -> Result<(), PhysicsError> {
        if !field.writable() {
            return Err(PhysicsError::ReadOnly { field: field.name() });
        }
        self.check_worlds(worlds)?;
        let expected: usize = worlds.iter().map(|&w| field.size(&self.models[w])).sum();
        if values.len() != expected {
            return Err(PhysicsError::Length { field: field.name(), expected, got: values.len() });
        }
        let mut at = 0;
        for &w in worlds {
            let dst = field.of_mut(&mut self.data[w]);
            dst.copy_from_slice(&values[at..at + dst.len()]);
            at += dst.len();
        }
        Ok(())
    }

    fn read(&self, field: Field, out: &mut [f64]) -> Result<(), PhysicsError> {
        let expected = self.layout.len(field);
        if out.len() != expected {
            return Err(PhysicsError::Length { field: field.name(), expected, got: out.len() });
        }
        for (w, d) in self.data.iter().enumerate() {
            out[self.layout.range(field, w)].copy_from_slice(field.of(d));
        }
        Ok(())
    }

    fn kinematics(&mut self) {
        self.data.par_iter_mut().zip(self.models.par_iter()).for_each(|(d, m)| {
            crate::kinematics(m, d);
            crate::com_pos(m, d);
            crate::com_vel(m, d);
        });
    }

    fn contacts(&self, ncon: &mut [usize], dropped: &mut [usize]) -> Result<(), PhysicsError> {
        let n = self.data.len();
        for (name, got) in [("ncon", ncon.len()), ("dropped contacts", dropped.len())] {
            if got != n {
                return Err(PhysicsError::Length { field: name, expected: n, got });
            }
        }
        for (w, d) in self.data.iter().enumerate() {
            ncon[w] = d.contact.len();
            dropped[w] = d.contact.dropped();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use mxt_scene::scene::{Actuator, Body, Geom, GeomType, Joint, JointType, Scene};

    /// A free torso with two hinged, motorised arms; contacts off so that
    /// the test does not depend on the collision stage.
    fn model() -> Model {
        let mut s = Scene::new("t");
        let mut torso = Body::new("torso", 0);
        torso.pos = [0.0, 0.0, 1.0];
        torso.joints.push(Joint::new("root", JointType::Free));
        torso.geoms.push(Geom::new(GeomType::Sphere, [0.2, 0.0, 0.0]));
        let t = s.push_body(torso);
        for (k, y) in [0.3, -0.3].into_iter().enumerate() {
            let mut arm = Body::new(format!("arm{k}"), t);
            arm.pos = [0.0, y, 0.0];
            let mut j = Joint::new(format!("hinge{k}"), JointType::Hinge);
            j.axis = [1.0, 0.0, 0.0];
            j.damping = 0.1;
            arm.joints.push(j);
            arm.geoms.push(Geom::new(GeomType::Capsule, [0.05, 0.2, 0.0]));
            s.push_body(arm);
            s.actuators.push(Actuator::motor(format!("m{k}"), format!("hinge{k}"), 1.0));
        }
        s.option.flags.contact = false;
        Model::from_scene(&s).expect("model")
    }

    fn set_ctrl(env: usize, k: usize, d: &mut Data) {
        let mut r = Rng::new((env * 1000 + k) as u64);
        for c in d.ctrl.iter_mut() {
            *c = r.range(-1.0, 1.0);
        }
    }

    fn start(b: &mut CpuPhysics) {
        for (i, d) in b.data_mut().iter_mut().enumerate() {
            d.qvel[0] = 0.1 * i as f64;
            d.qvel[6] = -0.2 * i as f64;
        }
    }

    #[test]
    fn nan_in_qvel_is_reported_with_env_and_field_and_reset() {
        let m = Arc::new(model());
        let mut b = CpuPhysics::new(m.clone(), 4).expect("batch");
        b.step(3);
        assert!(b.warnings().is_empty());
        let t = b.data()[2].time;
        b.data_mut()[2].qvel[7] = f64::NAN;
        b.data_mut()[1].qpos[0] = 2e10;
        let w = b.step(1).to_vec();
        assert_eq!(w.len(), 2, "{w:?}");
        assert_eq!((w[0].world, w[0].field, w[0].index), (1, Field::Qpos, 0));
        assert_eq!(w[0].value, 2e10);
        assert_eq!((w[1].world, w[1].field, w[1].index), (2, Field::Qvel, 7));
        assert!(w[1].value.is_nan());
        assert_eq!(w[1].time, t);
        // Reset, then stepped once from the reference state.
        let mut fresh = Data::new(&m);
        crate::step(&m, &mut fresh);
        assert_eq!(b.data()[2].qpos, fresh.qpos);
        assert_eq!(b.data()[2].time, m.opt.timestep);
        assert!(b.data().iter().all(|d| d.qpos.iter().chain(&d.qvel).all(|x| x.is_finite())));
        assert!(b.step(1).is_empty());
        assert!(w[1].to_string().contains("environment 2") && w[1].to_string().contains("qvel[7]"));
    }

    #[test]
    fn bad_acceleration_is_caught_after_forward() {
        let m = model();
        let mut d = Data::new(&m);
        d.qfrc_applied[6] = f64::INFINITY;
        let e = step_checked(&m, &mut d).expect_err("infinite force must be reported");
        assert_eq!((e.world, e.field), (0, Field::Qacc));
        assert!(d.qacc.iter().all(|x| x.is_finite()));
        assert!(step_checked(&m, &mut d).is_ok());
    }

    #[test]
    fn autoreset_disabled_reports_but_keeps_the_state() {
        let mut m = model();
        m.opt.disableflags |= disable::AUTORESET;
        let mut d = Data::new(&m);
        d.qpos[1] = f64::INFINITY;
        let e = step_checked(&m, &mut d).expect_err("reported");
        assert_eq!((e.field, e.index), (Field::Qpos, 1));
        assert!(!d.qpos[1].is_finite());
    }

    #[test]
    fn stable_batch_matches_sequential_stepping_bit_for_bit() {
        let m = model();
        let steps = 50;
        let mut seq: Vec<Data> = (0..7).map(|_| Data::new(&m)).collect();
        for (i, d) in seq.iter_mut().enumerate() {
            d.qvel[0] = 0.1 * i as f64;
            d.qvel[6] = -0.2 * i as f64;
            for k in 0..steps {
                set_ctrl(i, k, d);
                crate::step(&m, d);
            }
        }
        for (threads, chunk) in [(1, 0), (2, 0), (2, 1), (3, 5)] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
            let mut b = CpuPhysics::new(Arc::new(m.clone()), 7).expect("batch");
            b.set_chunk(chunk);
            start(&mut b);
            pool.install(|| {
                assert!(b.step_with(20, set_ctrl).is_empty());
                assert!(b.step_with(30, |e, k, d| set_ctrl(e, k + 20, d)).is_empty());
            });
            for (i, (a, s)) in b.data().iter().zip(&seq).enumerate() {
                assert_eq!(a.time, s.time);
                assert!(a.qpos.iter().zip(&s.qpos).all(|(x, y)| x.to_bits() == y.to_bits()), "env {i}, {threads} threads");
                assert!(a.qvel.iter().zip(&s.qvel).all(|(x, y)| x.to_bits() == y.to_bits()), "env {i}, {threads} threads");
            }
        }
    }

    #[test]
    fn environments_may_have_different_models() {
        let a = model();
        let mut s = Scene::new("ball");
        let mut b = Body::new("ball", 0);
        b.joints.push(Joint::new("free", JointType::Free));
        b.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(b);
        s.option.flags.contact = false;
        let ball = Model::from_scene(&s).expect("model");
        let (a, ball) = (Arc::new(a), Arc::new(ball));
        let mut batch = CpuPhysics::from_models(vec![a.clone(), ball.clone(), a.clone()]).expect("batch");
        assert!(batch.step(10).is_empty());
        assert_eq!(batch.data()[1].qpos.len(), 7);
        assert_eq!(batch.data()[0].qpos.len(), a.nq);
        assert!(batch.data()[1].qvel[2] < 0.0, "the ball falls");
        assert!(std::ptr::eq(batch.model(1), &*ball));
    }

    #[test]
    fn rollout_reads_and_writes_go_through_the_layout() {
        let a = Arc::new(model());
        let mut s = Scene::new("ball");
        let mut b = Body::new("ball", 0);
        b.joints.push(Joint::new("free", JointType::Free));
        b.geoms.push(Geom::new(GeomType::Sphere, [0.1, 0.0, 0.0]));
        s.push_body(b);
        s.option.flags.contact = false;
        let ball = Arc::new(Model::from_scene(&s).expect("model"));
        let models = vec![a.clone(), ball.clone(), a.clone()];
        let mut p = CpuPhysics::from_models(models.clone()).expect("batch");
        let layout = p.layout().clone();
        assert_eq!(layout.nworld(), 3);
        assert_eq!(layout.offsets(Field::Qpos), &[0, a.nq, a.nq + 7, 2 * a.nq + 7]);
        assert_eq!(layout.len(Field::Ctrl), 2 * a.nu);
        assert_eq!(layout.range(Field::Xpos, 1), 3 * a.nbody..3 * (a.nbody + ball.nbody));

        // A control sequence of 4 steps equals setting the controls by hand.
        let n = 4;
        let seq: Vec<f64> = (0..n * layout.len(Field::Ctrl)).map(|k| ((k * 7 % 11) as f64 - 5.0) / 5.0).collect();
        assert!(p.rollout(&seq, n).expect("rollout").is_empty());
        let mut by_hand: Vec<Data> = models.iter().map(|m| Data::new(m)).collect();
        for k in 0..n {
            for (w, d) in by_hand.iter_mut().enumerate() {
                let r = layout.range(Field::Ctrl, w);
                d.ctrl.copy_from_slice(&seq[k * layout.len(Field::Ctrl) + r.start..k * layout.len(Field::Ctrl) + r.end]);
                crate::step(&models[w], d);
            }
        }
        let mut qpos = vec![0.0; layout.len(Field::Qpos)];
        p.read(Field::Qpos, &mut qpos).expect("read");
        for (w, d) in by_hand.iter().enumerate() {
            assert!(qpos[layout.range(Field::Qpos, w)].iter().zip(&d.qpos).all(|(x, y)| x.to_bits() == y.to_bits()), "world {w}");
        }

        // Writes of chosen worlds, then kinematics: xpos follows the new qpos.
        let mut q = ball.qpos0.clone();
        q[2] = 5.0;
        p.write(Field::Qpos, &[1], &q).expect("write");
        p.kinematics();
        let mut xpos = vec![0.0; layout.len(Field::Xpos)];
        p.read(Field::Xpos, &mut xpos).expect("read");
        assert_eq!(xpos[layout.range(Field::Xpos, 1)][5], 5.0, "the ball's body is at the written height");

        // Reset of one world only.
        p.reset(&[0]).expect("reset");
        assert_eq!(p.data()[0].qpos, a.qpos0);
        assert_eq!(p.data()[0].time, 0.0);
        assert!(p.data()[2].time > 0.0);

        // Bad calls are errors that leave the batch as it was.
        assert!(matches!(p.write(Field::Xpos, &[0], &[0.0]), Err(PhysicsError::ReadOnly { .. })));
        assert!(matches!(p.write(Field::Qpos, &[7], &q), Err(PhysicsError::NoWorld { world: 7, nworld: 3 })));
        assert!(matches!(p.write(Field::Qpos, &[1], &q[..3]), Err(PhysicsError::Length { .. })));
        assert!(matches!(p.read(Field::Qvel, &mut [0.0; 2]), Err(PhysicsError::Length { .. })));
        assert!(matches!(p.rollout(&seq[..3], n), Err(PhysicsError::Length { .. })));
        assert!(p.reset(&[3]).is_err());
        let (mut ncon, mut dropped) = (vec![9; 3], vec![9; 3]);
        p.contacts(&mut ncon, &mut dropped).expect("contacts");
        assert_eq!((ncon, dropped), (vec![0; 3], vec![0; 3]), "contacts are off in these models");
    }

    #[test]
    fn the_state_handed_out_is_checked() {
        // A qpos made bad by the caller is reported at the start of the call
        // and never read back bad.
        let m = Arc::new(model());
        let mut p = CpuPhysics::new(m.clone(), 2).expect("batch");
        let mut q = m.qpos0.clone();
        q[0] = f64::NAN;
        p.write(Field::Qpos, &[1], &q).expect("write");
        let w = p.step(2).to_vec();
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].world, w[0].field, w[0].model.as_str()), (1, Field::Qpos, "t"));
        let mut qpos = vec![0.0; p.layout().len(Field::Qpos)];
        p.read(Field::Qpos, &mut qpos).expect("read");
        assert!(qpos.iter().all(|x| x.is_finite()));
    }
}
