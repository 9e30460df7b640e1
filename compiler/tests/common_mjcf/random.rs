//! Random scenes for the MJCF tests: canonical (as the reader produces them)
//! and physically valid (MuJoCo compiles them), drawn from a seed.

use mxt_compiler::scene::*;
use mxt_compiler::task::{Goal, Metric, ObjectInit, RewardKind, RewardTerm, Sampler, Task};
use mxt_math as math;

/// xorshift64*: small, seedable, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    pub fn coin(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    pub fn vec3(&mut self, lo: f64, hi: f64) -> Vec3 {
        [self.range(lo, hi), self.range(lo, hi), self.range(lo, hi)]
    }
    pub fn quat(&mut self) -> Quat {
        if self.coin(0.3) {
            return QUAT_IDENTITY;
        }
        math::quat_normalize([self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0)])
    }
    pub fn axis(&mut self) -> Vec3 {
        match self.below(4) {
            0 => [1.0, 0.0, 0.0],
            1 => [0.0, 1.0, 0.0],
            2 => [0.0, 0.0, -1.0],
            _ => math::normalize_or_keep(self.vec3(-1.0, 1.0)),
        }
    }
    pub fn name(&mut self, prefix: &str, k: usize) -> String {
        // Characters XML must escape, to test the writer's escaping.
        let odd = ["", "&", "<x>", "\"q\"", "'", "/", " sp"];
        format!("{prefix}{k}{}", odd[self.below(odd.len())])
    }
}

const TYPES: [GeomType; 5] = [GeomType::Sphere, GeomType::Capsule, GeomType::Ellipsoid, GeomType::Cylinder, GeomType::Box];

fn random_geom(r: &mut Rng, name: String, allow_plane: bool) -> Geom {
    let kind = if allow_plane && r.coin(0.2) { GeomType::Plane } else { TYPES[r.below(TYPES.len())] };
    let mut g = Geom::new(kind, r.vec3(0.02, 0.3));
    g.name = name;
    if kind != GeomType::Plane && kind != GeomType::Sphere && r.coin(0.4) {
        g.fromto =
            Some([r.range(-0.3, 0.3), r.range(-0.3, 0.3), r.range(-0.3, 0.3), r.range(-0.3, 0.3), r.range(-0.3, 0.3), r.range(-0.3, 0.3)]);
    } else {
        g.pos = r.vec3(-0.3, 0.3);
        g.quat = r.quat();
    }
    g.friction = [r.range(0.1, 2.0), r.range(0.0, 0.1), r.range(0.0, 0.01)];
    g.condim = [1, 3, 4, 6][r.below(4)];
    g.contype = r.below(3) as u32;
    g.conaffinity = r.below(3) as u32;
    g.priority = r.below(3) as i32 - 1;
    g.solmix = r.range(0.1, 2.0);
    g.solref = [r.range(0.005, 0.05), r.range(0.5, 2.0)];
    g.solimp = [r.range(0.5, 0.9), r.range(0.9, 0.99), r.range(0.0001, 0.01), 0.5, 2.0];
    g.margin = r.range(0.0, 0.01);
    g.gap = r.range(0.0, 0.005);
    if r.coin(0.3) {
        g.mass = Some(r.range(0.1, 5.0));
    }
    g.density = r.range(100.0, 2000.0);
    g.group = r.below(8) as i32;
    g.rgba = [r.unit(), r.unit(), r.unit(), 1.0];
    g
}

fn random_site(r: &mut Rng, name: String) -> Site {
    let mut s = Site::new(name);
    s.kind = TYPES[r.below(TYPES.len())];
    s.size = r.vec3(0.01, 0.1);
    if s.kind != GeomType::Sphere && r.coin(0.3) {
        s.fromto = Some([0.0, 0.0, 0.0, r.range(0.1, 0.3), 0.0, r.range(-0.3, 0.3)]);
    } else {
        s.pos = r.vec3(-0.2, 0.2);
        s.quat = r.quat();
    }
    s.group = r.below(5) as i32;
    s.rgba = [r.unit(), r.unit(), r.unit(), r.unit()];
    s
}

fn random_joint(r: &mut Rng, name: String, kind: JointType) -> Joint {
    let mut j = Joint::new(name, kind);
    j.pos = r.vec3(-0.1, 0.1);
    j.axis = r.axis();
    j.limited = kind != JointType::Free && r.coin(0.6);
    j.range = match kind {
        JointType::Ball => [0.0, r.range(0.1, 2.0)],
        _ if j.limited => [r.range(-2.0, -0.1), r.range(0.1, 2.0)],
        _ => [0.0, 0.0],
    };
    if matches!(kind, JointType::Hinge | JointType::Slide) {
        j.ref_ = r.range(-0.5, 0.5);
        j.springref = r.range(-0.5, 0.5);
    }
    j.stiffness = r.range(0.0, 5.0);
    j.damping = r.range(0.0, 2.0);
    j.armature = r.range(0.0, 0.1);
    j.frictionloss = r.range(0.0, 0.1);
    j.margin = r.range(0.0, 0.01);
    j.solreflimit = [r.range(0.005, 0.05), 1.0];
    j.solimplimit = [0.0, 0.99, 0.01, 0.5, 2.0];
    j.solreffriction = [0.02, r.range(0.5, 1.5)];
    j
}

fn random_task(r: &mut Rng, bodies: &[String]) -> Task {
    let pick = |r: &mut Rng| bodies[r.below(bodies.len())].clone();
    Task {
        family: ["reach", "touch", "push"][r.below(3)].to_string(),
        root: pick(r),
        goals: (0..1 + r.below(2))
            .map(|_| Goal {
                body: pick(r),
                targets: vec![pick(r), pick(r)],
                metric: if r.coin(0.5) { Metric::Xy } else { Metric::Z },
                sampler: if r.coin(0.5) {
                    Some(Sampler::Annulus { r_min: r.range(0.0, 1.0), r_max: r.range(1.0, 5.0), z: r.range(0.0, 1.0) })
                } else {
                    None
                },
                d_min: r.range(0.0, 0.5),
                d_max: r.range(1.0, 10.0),
            })
            .collect(),
        objects: vec![ObjectInit { body: pick(r), sampler: Sampler::UniformZ { z_min: 0.1, z_max: r.range(0.2, 1.0) } }],
        reward: vec![RewardTerm {
            kind: RewardKind::Nearest,
            a: vec![pick(r)],
            b: pick(r),
            scale: r.range(-2.0, 2.0),
            offset: r.unit() / 3.0,
        }],
        success_bonus: r.range(0.0, 10.0),
        episode_length: 1000,
        frame_skip: 1 + r.below(5) as u32,
    }
}

/// A random valid scene: every moving body has mass, ranges are ordered,
/// names are unique, `fromto` geoms and sites keep pos = 0, quat = identity.
pub fn random_scene(seed: u64) -> Scene {
    let mut r = Rng::new(seed);
    let mut s = Scene::new(r.name("model", seed as usize % 100));
    s.compiler.inertiafromgeom = [InertiaFromGeom::Auto, InertiaFromGeom::True, InertiaFromGeom::False][r.below(3)];
    if r.coin(0.3) {
        s.compiler.boundmass = r.range(0.0, 0.1);
        s.compiler.boundinertia = r.range(0.0, 1e-3);
    }
    if r.coin(0.2) {
        s.compiler.settotalmass = r.range(1.0, 50.0);
    }
    s.compiler.balanceinertia = r.coin(0.5);
    let o = &mut s.option;
    o.timestep = r.range(0.001, 0.02);
    o.gravity = [0.0, r.range(-1.0, 1.0), r.range(-10.0, -5.0)];
    o.wind = r.vec3(-1.0, 1.0);
    o.density = r.range(0.0, 2.0);
    o.viscosity = r.range(0.0, 0.1);
    o.impratio = r.range(1.0, 10.0);
    o.tolerance = r.range(1e-10, 1e-6);
    o.integrator = [Integrator::Euler, Integrator::RK4, Integrator::Implicit, Integrator::ImplicitFast][r.below(4)];
    o.cone = if r.coin(0.5) { Cone::Pyramidal } else { Cone::Elliptic };
    o.jacobian = [Jacobian::Dense, Jacobian::Sparse, Jacobian::Auto][r.below(3)];
    o.solver = [Solver::PGS, Solver::CG, Solver::Newton][r.below(3)];
    o.iterations = 1 + r.below(200) as u32;
    o.ccd_iterations = 1 + r.below(100) as u32;
    o.o_solimp[0] = r.range(0.5, 0.9);
    o.flags.contact = r.coin(0.8);
    o.flags.gravity = r.coin(0.8);
    o.flags.filterparent = r.coin(0.5);
    o.flags.island = r.coin(0.5);
    o.flags.multiccd = r.coin(0.5);
    o.flags.energy = r.coin(0.5);
    if r.coin(0.5) {
        s.size.njmax = Some(r.below(5000) as i64);
        s.size.nconmax = Some(r.below(500) as i64);
    }
    // MuJoCo accepts memory or njmax, not both.
    if s.size.njmax.is_none() && r.coin(0.3) {
        s.size.memory = Some("10M".to_string());
    }

    // World geoms and sites (planes allowed here only).
    let mut geom_names = Vec::new();
    let mut ng = 0;
    for _ in 0..r.below(3) {
        let name = r.name("wg", ng);
        let g = random_geom(&mut r, name, true);
        ng += 1;
        geom_names.push(g.name.clone());
        s.bodies[0].geoms.push(g);
    }
    if r.coin(0.5) {
        let site = random_site(&mut r, "world_site".into());
        s.bodies[0].sites.push(site);
    }

    // A depth-first body tree.
    let nbodies = 1 + r.below(7);
    let mut joints: Vec<(String, JointType)> = Vec::new();
    let mut nj = 0;
    let mut stack = vec![0usize];
    for b in 0..nbodies {
        while stack.len() > 1 && r.coin(0.4) {
            stack.pop();
        }
        let parent = *stack.last().unwrap();
        let mut body = Body::new(r.name("body", b), parent);
        body.pos = r.vec3(-0.5, 0.5);
        body.quat = r.quat();
        let mocap = parent == 0 && r.coin(0.15);
        body.mocap = mocap;
        if !mocap {
            if parent == 0 && r.coin(0.4) {
                joints.push((format!("free{nj}"), JointType::Free));
                body.joints.push(random_joint(&mut r, format!("free{nj}"), JointType::Free));
                nj += 1;
            } else {
                for _ in 0..r.below(3) {
                    let mut kind = [JointType::Hinge, JointType::Hinge, JointType::Slide, JointType::Ball][r.below(4)];
                    // MuJoCo rejects a rotation after a ball joint in one body.
                    if body.joints.iter().any(|j| j.kind == JointType::Ball) {
                        kind = JointType::Slide;
                    }
                    let name = r.name("j", nj);
                    nj += 1;
                    joints.push((name.clone(), kind));
                    body.joints.push(random_joint(&mut r, name, kind));
                }
            }
        }
        let ngeoms = r.below(4);
        for k in 0..ngeoms {
            let name = if r.coin(0.3) { String::new() } else { r.name("g", ng) };
            ng += 1;
            let mut g = random_geom(&mut r, name, false);
            // The first geom always counts towards inertia.
            if k == 0 {
                g.group = r.below(6) as i32;
            }
            if !g.name.is_empty() {
                geom_names.push(g.name.clone());
            }
            body.geoms.push(g);
        }
        let explicit = s.compiler.inertiafromgeom == InertiaFromGeom::False || ngeoms == 0 || r.coin(0.3);
        if explicit {
            // Principal moments satisfying the triangle inequality.
            let a = r.range(0.01, 0.1);
            let b = r.range(0.01, 0.1);
            let c = r.range((a - b).abs() + 1e-3, a + b);
            body.inertial = Some(Inertial { pos: r.vec3(-0.1, 0.1), quat: r.quat(), mass: r.range(0.1, 3.0), diaginertia: [a, b, c] });
        }
        if s.compiler.inertiafromgeom == InertiaFromGeom::True && ngeoms == 0 {
            body.geoms.push(random_geom(&mut r, String::new(), false));
            body.geoms.last_mut().unwrap().group = 0;
        }
        for k in 0..r.below(3) {
            let site = random_site(&mut r, format!("site{b}_{k}"));
            body.sites.push(site);
        }
        let idx = s.push_body(body);
        if !mocap {
            stack.push(idx);
        }
    }

    for (k, (joint, kind)) in joints.iter().enumerate() {
        if *kind == JointType::Free || *kind == JointType::Ball || r.coin(0.3) {
            continue;
        }
        let mut a = Actuator::motor(r.name("act", k), joint.clone(), r.range(1.0, 300.0));
        a.ctrllimited = r.coin(0.7);
        a.ctrlrange = if a.ctrllimited { [-r.range(0.1, 2.0), r.range(0.1, 2.0)] } else { [0.0, 0.0] };
        a.forcelimited = r.coin(0.3);
        a.forcerange = if a.forcelimited { [-r.range(1.0, 10.0), r.range(1.0, 10.0)] } else { [0.0, 0.0] };
        match r.below(3) {
            0 => {}
            1 => {
                a.biastype = BiasType::Affine;
                a.gainprm[0] = r.range(1.0, 20.0);
                a.biasprm[1] = -a.gainprm[0];
                a.biasprm[2] = -r.range(0.0, 2.0);
            }
            _ => {
                a.dyntype = DynType::Filter;
                a.dynprm[0] = r.range(0.01, 0.1);
                a.gaintype = GainType::Affine;
                a.gainprm[1] = r.range(-1.0, 1.0);
                a.actlimited = r.coin(0.5);
                a.actrange = if a.actlimited { [-1.0, 1.0] } else { [0.0, 0.0] };
            }
        }
        s.actuators.push(a);
    }

    // Fixed tendons over the hinges and slides, some driven by an actuator.
    let scalar: Vec<&String> = joints.iter().filter(|(_, k)| matches!(k, JointType::Hinge | JointType::Slide)).map(|(n, _)| n).collect();
    if !scalar.is_empty() {
        for k in 0..r.below(3) {
            let mut t = Tendon::new(if r.coin(0.8) { r.name("tendon", k) } else { String::new() });
            let mut pool = scalar.clone();
            for _ in 0..1 + r.below(pool.len().min(3)) {
                let j = pool.remove(r.below(pool.len()));
                t.joints.push(TendonJoint { joint: j.clone(), coef: r.range(-2.0, 2.0) });
            }
            t.limited = r.coin(0.5);
            t.range = if t.limited { [-r.range(0.1, 1.0), r.range(0.1, 1.0)] } else { [0.0, 0.0] };
            t.margin = r.range(0.0, 0.1);
            t.stiffness = r.range(0.0, 5.0);
            t.damping = r.range(0.0, 1.0);
            t.frictionloss = if r.coin(0.5) { r.range(0.0, 0.5) } else { 0.0 };
            t.springlength = match r.below(3) {
                0 => [-1.0, -1.0],
                1 => [r.range(-0.5, 0.5); 2],
                _ => {
                    let lo = r.range(-0.5, 0.0);
                    [lo, lo + r.range(0.0, 0.5)]
                }
            };
            t.solreflimit = [r.range(0.01, 0.05), r.range(0.5, 1.5)];
            t.solimpfriction[0] = r.range(0.5, 0.9);
            t.group = r.below(4) as i32;
            if !t.name.is_empty() && r.coin(0.5) {
                let mut a = Actuator::motor(r.name("tendon_act", k), t.name.clone(), r.range(0.5, 5.0));
                a.trntype = TrnType::Tendon;
                s.actuators.push(a);
            }
            s.tendons.push(t);
        }
    }

    let names: Vec<String> = s.bodies.iter().map(|b| b.name.clone()).collect();
    for k in 0..r.below(3) {
        let (b1, b2) = (names[r.below(names.len())].clone(), names[r.below(names.len())].clone());
        s.excludes.push(Exclude { name: if r.coin(0.5) { format!("ex{k}") } else { String::new() }, body1: b1, body2: b2 });
    }
    if geom_names.len() >= 2 && r.coin(0.5) {
        s.pairs.push(ContactPair {
            name: "pair0".into(),
            geom1: geom_names[0].clone(),
            geom2: geom_names[1].clone(),
            condim: [1, 3, 4, 6][r.below(4)],
            friction: [r.range(0.1, 1.0), r.range(0.1, 1.0), 0.005, 0.0001, 0.0001],
            solref: [0.02, 1.0],
            solreffriction: [0.0, 0.0],
            solimp: DEFAULT_SOLIMP,
            margin: r.range(0.0, 0.01),
            gap: 0.0,
        });
    }
    if r.coin(0.5) {
        s.task = Some(random_task(&mut r, &names[1..]));
    }
    // Sensors and keyframes draw from their own stream, so the rest of each
    // seed's scene is as it was before they existed.
    random_sensors_and_keys(&mut Rng::new(seed ^ 0x5e45_0b5e_47ee_d001), &mut s);
    s
}

/// Sensors of every type on the scene's named objects, and keyframes of the
/// scene's sizes.
fn random_sensors_and_keys(r: &mut Rng, s: &mut Scene) {
    let sites: Vec<String> = s.bodies.iter().flat_map(|b| b.sites.iter().map(|x| x.name.clone())).filter(|n| !n.is_empty()).collect();
    let geoms: Vec<String> = s.bodies.iter().flat_map(|b| b.geoms.iter().map(|g| g.name.clone())).filter(|n| !n.is_empty()).collect();
    let bodies: Vec<String> = s.bodies.iter().map(|b| b.name.clone()).collect();
    let joints: Vec<(String, JointType, bool)> = s.joints().map(|(_, j)| (j.name.clone(), j.kind, j.limited)).collect();
    let tendons: Vec<(String, bool)> = s.tendons.iter().filter(|t| !t.name.is_empty()).map(|t| (t.name.clone(), t.limited)).collect();
    let actuators: Vec<String> = s.actuators.iter().map(|a| a.name.clone()).collect();
    let pick = |r: &mut Rng, v: &[String]| v[r.below(v.len())].clone();
    for k in 0..r.below(12) {
        let kind = SensorType::ALL[r.below(SensorType::ALL.len())];
        let mut sensor = Sensor::new(kind, ObjType::Unknown, "");
        let object = match kind.target() {
            SensorTarget::Site if !sites.is_empty() => Some((ObjType::Site, pick(r, &sites))),
            SensorTarget::Body => Some((ObjType::Body, pick(r, &bodies))),
            SensorTarget::Actuator if !actuators.is_empty() => Some((ObjType::Actuator, pick(r, &actuators))),
            SensorTarget::Joint => {
                let ok: Vec<String> = joints
                    .iter()
                    .filter(|(_, t, limited)| match kind {
                        SensorType::BallQuat | SensorType::BallAngVel => *t == JointType::Ball,
                        _ if kind.reads_limit() => *limited && matches!(t, JointType::Hinge | JointType::Slide | JointType::Ball),
                        _ => matches!(t, JointType::Hinge | JointType::Slide),
                    })
                    .map(|(n, _, _)| n.clone())
                    .collect();
                (!ok.is_empty()).then(|| (ObjType::Joint, pick(r, &ok)))
            }
            SensorTarget::Tendon => {
                let ok: Vec<String> = tendons.iter().filter(|(_, l)| *l || !kind.reads_limit()).map(|(n, _)| n.clone()).collect();
                (!ok.is_empty()).then(|| (ObjType::Tendon, pick(r, &ok)))
            }
            SensorTarget::Frame => {
                let (t, pool) = random_frame(r, &sites, &geoms, &bodies);
                Some((t, pick(r, pool)))
            }
            SensorTarget::None => Some((ObjType::Unknown, String::new())),
            _ => None,
        };
        let Some((objtype, objname)) = object else { continue };
        (sensor.objtype, sensor.objname) = (objtype, objname);
        if kind.takes_reference() && r.coin(0.4) {
            let (t, pool) = random_frame(r, &sites, &geoms, &bodies);
            (sensor.reftype, sensor.refname) = (t, pick(r, pool));
        }
        if r.coin(0.5) {
            sensor.name = format!("sensor{k}");
        }
        sensor.noise = if r.coin(0.3) { r.range(0.0, 0.1) } else { 0.0 };
        let clampable = !matches!(kind.datatype(), SensorDataType::Axis | SensorDataType::Quaternion);
        sensor.cutoff = if clampable && r.coin(0.3) { r.range(0.1, 5.0) } else { 0.0 };
        s.sensors.push(sensor);
    }
    let nq: usize = s.joints().map(|(_, j)| j.kind.nq()).sum();
    let nv: usize = s.joints().map(|(_, j)| j.kind.nv()).sum();
    let nmocap = s.bodies.iter().filter(|b| b.mocap).count();
    let nu = s.actuators.len();
    for k in 0..r.below(3) {
        let mut key = Keyframe { name: if r.coin(0.5) { format!("key{k}") } else { String::new() }, ..Keyframe::default() };
        key.time = if r.coin(0.5) { r.range(0.0, 2.0) } else { 0.0 };
        let vector = |r: &mut Rng, n: usize| if n > 0 && r.coin(0.6) { (0..n).map(|_| r.range(-1.0, 1.0)).collect() } else { Vec::new() };
        key.qpos = vector(r, nq);
        key.qvel = vector(r, nv);
        key.ctrl = vector(r, nu);
        key.mpos = vector(r, 3 * nmocap);
        key.mquat = vector(r, 4 * nmocap);
        s.keyframes.push(key);
    }
}

/// A frame object type and the names of that type (sites and geoms only
/// where the scene has named ones; bodies always).
fn random_frame<'a>(r: &mut Rng, sites: &'a [String], geoms: &'a [String], bodies: &'a [String]) -> (ObjType, &'a [String]) {
    match r.below(4) {
        0 if !sites.is_empty() => (ObjType::Site, sites),
        1 if !geoms.is_empty() => (ObjType::Geom, geoms),
        2 => (ObjType::XBody, bodies),
        _ => (ObjType::Body, bodies),
    }
}
