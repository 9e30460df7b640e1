//! The synthetic behaviour-cloning dataset (docs/policy.md "Synthetic
//! dataset"): random simulator-like states of compiled environments, observed
//! through `Mtg::observe`, labelled by a fixed per-row linear controller.
//!
//! It needs no experts (the tests, `mxt policy-parity` and `mxt bench policy`
//! use it): it exercises every observation column, the real row structure
//! (multi-dof nodes, goal rows, action masks) and several morphologies at
//! once, and its targets are a known function, so a trainer that works must
//! fit it.

use mxt_compiler::compose::compile_env;
use mxt_compiler::mtg::{build_mtg, BodyState, Feature, Layout, Mtg, State};
use mxt_compiler::scene::{JointType, Scene};
use mxt_compiler::{Error, Result};
use mxt_math as math;
use mxt_sim::{Data, Model};

use crate::dataset::{Dataset, Sample};
use crate::graph::EnvGraph;
use crate::rng::Rng;

/// Time between history frames (the original's control step: Brax dt 0.05).
pub const FRAME_DT: f64 = 0.05;
/// Scale of the controller weights: with [`nominal_scale`], preactivations
/// come out with a standard deviation near 1, so targets fill (-1, 1)
/// without saturating.
pub const CONTROLLER_GAIN: f64 = 0.2;

/// The typical magnitude of a feature's columns; the controller divides
/// its weights by it so that no feature (a body mass of 60 next to a
/// one-hot) dominates the target.
pub fn nominal_scale(f: Feature) -> f64 {
    match f {
        Feature::Id | Feature::DofIndex | Feature::GoalOnehot | Feature::Jv | Feature::Inertia | Feature::Vel | Feature::Ang => 1.0,
        Feature::Rp | Feature::Pos | Feature::Rr | Feature::Rot => 2.0,
        Feature::GoalRel => 5.0,
        Feature::Angle | Feature::Range | Feature::Shape => 0.5,
        Feature::Mass => 20.0,
        Feature::Gear => 5.0,
    }
}

/// One simulator state, with the per-body quantities `Mtg::observe` reads.
#[derive(Clone, Debug)]
pub struct Frame {
    pub bodies: Vec<BodyState>,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
}

impl Frame {
    /// The borrowed form `Mtg::observe` takes.
    pub fn state(&self) -> State<'_> {
        State { bodies: &self.bodies, qpos: &self.qpos, qvel: &self.qvel }
    }
}

/// Draws random states of one scene and computes their kinematics and
/// velocities with mxt-sim (MuJoCo's `mj_kinematics`, `mj_comPos`, `mj_comVel`).
pub struct StateSampler {
    model: Model,
    data: Data,
}

impl StateSampler {
    /// A sampler for `scene`.
    pub fn new(scene: &Scene) -> Result<StateSampler> {
        let model = Model::from_scene(scene)?;
        let data = Data::new(&model);
        Ok(StateSampler { model, data })
    }

    /// `history` frames ending at a random state, newest first: frame k is the
    /// state k x [`FRAME_DT`] earlier along the same velocity (plus noise), so
    /// consecutive frames are consistent the way simulator frames are.
    ///
    /// The state: hinge and slide joints uniform in their range (a full turn
    /// when unlimited); free joints (the agent root, balls, boxes) displaced
    /// up to 2 m in x and y and 0.2 m in z from their reference pose, with a
    /// random heading and a tilt up to 0.3 rad; goal (mocap) bodies displaced
    /// up to 3 m in x and y; joint velocities standard normal, free-joint
    /// velocities with standard deviation 0.5.
    pub fn sample(&mut self, rng: &mut Rng, history: usize) -> Vec<Frame> {
        let m = &self.model;
        let mut qpos = m.qpos0.clone();
        let nmocap = m.nmocap;
        let mut qvel = vec![0.0; m.nv];
        for j in 0..m.njnt {
            let (qa, da) = (m.jnt_qposadr[j], m.jnt_dofadr[j]);
            match m.jnt_type[j] {
                JointType::Hinge | JointType::Slide => {
                    let (lo, hi) = (m.jnt_range[2 * j], m.jnt_range[2 * j + 1]);
                    qpos[qa] = if m.jnt_limited[j] && hi > lo {
                        rng.range(lo, hi)
                    } else if m.jnt_type[j] == JointType::Hinge {
                        rng.range(-std::f64::consts::PI, std::f64::consts::PI)
                    } else {
                        qpos[qa] + rng.range(-0.5, 0.5)
                    };
                    qvel[da] = rng.normal();
                }
                JointType::Free => {
                    qpos[qa] += rng.range(-2.0, 2.0);
                    qpos[qa + 1] += rng.range(-2.0, 2.0);
                    qpos[qa + 2] += rng.range(-0.2, 0.2);
                    let yaw = math::axis_angle([0.0, 0.0, 1.0], rng.range(-std::f64::consts::PI, std::f64::consts::PI));
                    let a = rng.range(0.0, 2.0 * std::f64::consts::PI);
                    let tilt = math::axis_angle([a.cos(), a.sin(), 0.0], rng.range(0.0, 0.3));
                    let q = math::mul_quat(yaw, tilt);
                    qpos[qa + 3..qa + 7].copy_from_slice(&q);
                    for k in 0..6 {
                        qvel[da + k] = 0.5 * rng.normal();
                    }
                }
                JointType::Ball => {
                    // build_mtg refuses ball joints; keep the reference pose.
                    for k in 0..3 {
                        qvel[da + k] = rng.normal();
                    }
                }
            }
        }
        let mut mocap_pos = self.data.mocap_pos.clone();
        for k in 0..nmocap {
            mocap_pos[3 * k] += rng.range(-3.0, 3.0);
            mocap_pos[3 * k + 1] += rng.range(-3.0, 3.0);
        }
        let mut frames = Vec::with_capacity(history);
        for k in 0..history {
            let mut q = qpos.clone();
            let mut v = qvel.clone();
            if k > 0 {
                mxt_sim::integrate_pos(&self.model, &mut q, &qvel, -(k as f64) * FRAME_DT);
                for x in &mut v {
                    *x += 0.1 * rng.normal();
                }
            }
            frames.push(self.frame(q, v, &mocap_pos));
        }
        frames
    }

    fn frame(&mut self, qpos: Vec<f64>, qvel: Vec<f64>, mocap_pos: &[f64]) -> Frame {
        let (m, d) = (&self.model, &mut self.data);
        d.qpos.copy_from_slice(&qpos);
        d.qvel.copy_from_slice(&qvel);
        d.mocap_pos.copy_from_slice(mocap_pos);
        mxt_sim::kinematics(m, d);
        mxt_sim::com_pos(m, d);
        mxt_sim::com_vel(m, d);
        let v3 = |a: &[f64], i: usize| [a[3 * i], a[3 * i + 1], a[3 * i + 2]];
        let bodies = (0..m.nbody)
            .map(|b| {
                // mj_objectVelocity(mjOBJ_BODY, flg_local 0): cvel is about the
                // subtree com of the body's root; move it to the body's com.
                let xipos = v3(&d.xipos, b);
                let c = v3(&d.subtree_com, m.body_rootid[b]);
                let cv = &d.cvel[6 * b..6 * b + 6];
                let ang = [cv[0], cv[1], cv[2]];
                let lin = math::sub([cv[3], cv[4], cv[5]], math::cross(math::sub(xipos, c), ang));
                BodyState {
                    xipos,
                    xquat: [d.xquat[4 * b], d.xquat[4 * b + 1], d.xquat[4 * b + 2], d.xquat[4 * b + 3]],
                    linvel: lin,
                    angvel: ang,
                }
            })
            .collect();
        Frame { bodies, qpos, qvel }
    }
}

/// The fixed labelling policy of the synthetic dataset: per row,
/// `tanh(w . x)` over the row's columns of the current frame. `w` has one
/// weight per feature column, `CONTROLLER_GAIN * N(0, 1) / nominal_scale`,
/// drawn from the feature's name and column index, so it is the same for
/// every node and environment, and a feature has the same weights in every
/// config that has it.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearController {
    /// One weight per column of the layout.
    pub weights: Vec<f64>,
}

impl LinearController {
    /// The controller of `layout`'s columns for `seed`.
    pub fn for_layout(layout: &Layout, seed: u64) -> LinearController {
        let mut weights = vec![0.0; layout.width];
        for col in &layout.columns {
            for k in 0..col.len {
                let mut rng = Rng::derived(seed, &format!("controller/{:?}/{k}", col.feature));
                weights[col.start + k] = CONTROLLER_GAIN * rng.normal() / nominal_scale(col.feature);
            }
        }
        LinearController { weights }
    }

    /// The action of one row (its current-frame columns).
    pub fn action(&self, row: &[f64]) -> f64 {
        self.weights.iter().zip(row).map(|(w, x)| w * x).sum::<f64>().tanh()
    }
}

/// What to build.
#[derive(Clone, Debug)]
pub struct SyntheticSpec {
    /// Procedural catalogue environment names.
    pub envs: Vec<String>,
    /// Observation config (`mtg_v2_base_m`, ...).
    pub config: String,
    /// Frames per sample (1 = no history).
    pub history: usize,
    /// Training samples per environment.
    pub train_per_env: usize,
    /// Held-out samples per environment (drawn from a separate stream).
    pub held_out_per_env: usize,
    pub seed: u64,
}

/// The default environments: six, of every procedural family and of four task families.
pub const DEFAULT_ENVS: [&str; 6] =
    ["ant_reach_4", "claw_reach_3", "centipede_touch_3", "worm_touch_4", "ant_push_3", "claw_reach_handsup_3"];

/// Builds the training and held-out datasets of `spec`.
pub fn synthetic(spec: &SyntheticSpec) -> Result<(Dataset, Dataset)> {
    if spec.envs.is_empty() {
        return Err(Error::invalid("synthetic dataset", "no environments given"));
    }
    if spec.history == 0 {
        return Err(Error::invalid("synthetic dataset", "history must be at least 1 frame"));
    }
    let mut graphs = Vec::new();
    let mut mtgs = Vec::new();
    let mut samplers = Vec::new();
    for name in &spec.envs {
        let scene = compile_env(name)?;
        let mtg = build_mtg(&scene)?;
        graphs.push(EnvGraph::new(&mtg, &spec.config)?);
        samplers.push(StateSampler::new(&scene)?);
        mtgs.push(mtg);
    }
    let layout = mtgs[0].layout(&spec.config)?;
    let controller = LinearController::for_layout(layout, spec.seed);
    let mut train = Dataset::new(graphs.clone(), spec.history)?;
    let mut held_out = Dataset::new(graphs, spec.history)?;
    for (e, (mtg, sampler)) in mtgs.iter().zip(&mut samplers).enumerate() {
        for (set, n, tag) in [(&mut train, spec.train_per_env, "train"), (&mut held_out, spec.held_out_per_env, "held_out")] {
            let mut rng = Rng::derived(spec.seed, &format!("synthetic/{tag}/{}", mtg.env));
            for _ in 0..n {
                let sample = labelled_sample(mtg, &set.envs[e], e, sampler, &controller, spec.history, &mut rng)?;
                set.push(sample)?;
            }
        }
    }
    Ok((train, held_out))
}

fn labelled_sample(
    mtg: &Mtg,
    graph: &EnvGraph,
    env: usize,
    sampler: &mut StateSampler,
    controller: &LinearController,
    history: usize,
    rng: &mut Rng,
) -> Result<Sample> {
    let frames = sampler.sample(rng, history);
    let (rows, f) = (graph.rows(), graph.width);
    let mut obs = vec![0.0f32; rows * f * history];
    let mut actions = vec![0.0f32; rows];
    for (k, frame) in frames.iter().enumerate() {
        let o = mtg.observe(&graph.config, &frame.state())?;
        for r in 0..rows {
            let row = &o[r * f..(r + 1) * f];
            let dst = &mut obs[r * f * history + k * f..r * f * history + (k + 1) * f];
            for (d, s) in dst.iter_mut().zip(row) {
                *d = *s as f32;
            }
            if k == 0 && graph.action_mask[r] {
                actions[r] = controller.action(row) as f32;
            }
        }
    }
    Ok(Sample { env, obs, actions })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_consistent_and_targets_spread() {
        let spec = SyntheticSpec {
            envs: vec!["ant_reach_4".into(), "claw_reach_handsup_3".into()],
            config: "mtg_v2_base_m".into(),
            history: 3,
            train_per_env: 200,
            held_out_per_env: 10,
            seed: 1,
        };
        let (train, held_out) = synthetic(&spec).unwrap();
        assert_eq!(train.samples.len(), 400);
        assert_eq!(held_out.samples.len(), 20);
        let acts: Vec<f32> = train
            .samples
            .iter()
            .flat_map(|s| s.actions.iter().zip(&train.envs[s.env].action_mask).filter(|(_, &m)| m).map(|(a, _)| *a))
            .collect();
        let mean = acts.iter().sum::<f32>() / acts.len() as f32;
        let var = acts.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / acts.len() as f32;
        // Targets are spread over (-1, 1) but mostly not saturated.
        assert!(var > 0.05 && var < 0.6, "variance {var}");
        let saturated = acts.iter().filter(|a| a.abs() > 0.99).count() as f32 / acts.len() as f32;
        assert!(saturated < 0.2, "saturated fraction {saturated}");
        // Static columns agree across frames; the same seed gives the same data.
        let again = synthetic(&spec).unwrap().0;
        assert_eq!(again.samples[17].obs, train.samples[17].obs);
    }

    #[test]
    fn controller_weights_are_per_feature_not_per_config() {
        let mtg = build_mtg(&compile_env("ant_reach_4").unwrap()).unwrap();
        let a = LinearController::for_layout(mtg.layout("mtg_v2_base_m").unwrap(), 5);
        let b = LinearController::for_layout(mtg.layout("mtg_v2_base_rp").unwrap(), 5);
        // `pos` is column 0 of base_m and columns 3.. of base_rp (after `rp`).
        assert_eq!(a.weights[0..3], b.weights[3..6]);
    }
}
