//! Random MJCF models for parity tests (a test utility, in the spirit of
//! MJX's random-model parity tests): random kinematic trees with free, ball,
//! hinge and slide joints (several per body), random frames written in every
//! orientation form, geoms of every primitive type (sizes, densities, masses,
//! `fromto`), explicit inertials, armature, damping, stiffness, springref and
//! ref, actuators of each kind (`motor`, `position`, `general` with affine
//! gain and bias), random gravity, timestep and integrator, and fixed
//! tendons over the hinges and slides (coefficients, stiffness with either
//! spring-length form, damping, friction loss, limits with margins and
//! solver parameters) with tendon actuators. The tendons draw from their
//! own random stream, so adding them left the rest of each seed's model
//! as it was. With [`GenOptions::sensors`] and [`GenOptions::keyframes`]
//! (off by default) models also get sites, sensors of every type mxt
//! simulates and keyframes, again from their own stream, the rest of the
//! text unchanged.
//!
//! The output is MJCF text, so the same model goes through mxt's MJCF reader
//! and through MuJoCo's. Same seed and options, same bytes.

use std::fmt::Write;

use mxt_sim::rng::Rng;

/// What the generator may produce.
#[derive(Clone, Debug)]
pub struct GenOptions {
    /// Maximum number of bodies besides the world.
    pub max_bodies: usize,
    /// Maximum tree depth below the world.
    pub max_depth: usize,
    /// Maximum children per body.
    pub max_children: usize,
    /// The integrator; `None` picks Euler, implicitfast or RK4 at random.
    pub integrator: Option<&'static str>,
    /// Write `<flag contact="disable" limit="disable"/>` (mxt has no constraints yet).
    pub disable_constraints: bool,
    /// Keep parameters in a range where 1000-step trajectories stay smooth
    /// (damping everywhere, moderate stiffness and speeds).
    pub gentle: bool,
    /// Add fixed tendons and tendon actuators (off for backends without them).
    pub tendons: bool,
    /// Add sensors of every type mxt simulates on the model's objects (off
    /// by default: for backends without sensors, and so that models made
    /// before sensors existed stay as they were).
    pub sensors: bool,
    /// Add keyframes (full or partial states) of the model's sizes.
    pub keyframes: bool,
}

impl Default for GenOptions {
    fn default() -> Self {
        GenOptions {
            max_bodies: 8,
            max_depth: 4,
            max_children: 3,
            integrator: None,
            disable_constraints: true,
            gentle: false,
            tendons: true,
            sensors: false,
            keyframes: false,
        }
    }
}

/// A random model with default options.
pub fn random_mjcf(seed: u64) -> String {
    random_mjcf_with(seed, &GenOptions::default())
}

/// A random model.
pub fn random_mjcf_with(seed: u64, opts: &GenOptions) -> String {
    let xml = Gen { rng: Rng::new(seed), opts: opts.clone(), nbodies: 0, njoints: 0, ngeoms: 0, actuated: Vec::new(), degrees: false }
        .model(seed);
    with_sensors_and_keys(xml, seed, opts)
}

/// Seeds the tendons' random stream (xor with the model's seed).
const TENDON_STREAM: u64 = 0x7e4d_0f1e_d5a1_2b33;
/// Seeds the sensors' and keyframes' random stream (xor with the model's seed).
const SENSOR_STREAM: u64 = 0x5e45_0b5e_47ee_d002;

/// `xml` with `<sensor>` and `<keyframe>` sections as `opts` asks, drawn
/// from their own stream over the objects of the finished model (read back
/// with mxt's reader), so the rest of the model is the same text as without.
fn with_sensors_and_keys(xml: String, seed: u64, opts: &GenOptions) -> String {
    if !opts.sensors && !opts.keyframes {
        return xml;
    }
    let mut rng = Rng::new(seed ^ SENSOR_STREAM);
    // Sites for the site sensors (touch zones of every shape): they change
    // nothing else in the model.
    let xml = if opts.sensors { with_sites(&xml, &mut rng) } else { xml };
    // The generator's models are read by mxt (its tests check it); one that
    // were not would simply get no sensors.
    let Ok(scene) = mxt_compiler::mjcf::read_mjcf_str(&xml, "random") else { return xml };
    let mut extra = String::new();
    if opts.sensors {
        let sensors = random_sensors(&mut rng, &scene);
        if !sensors.is_empty() {
            let _ = writeln!(extra, "  <sensor>\n{sensors}  </sensor>");
        }
    }
    if opts.keyframes {
        let keys = random_keys(&mut rng, &scene);
        if !keys.is_empty() {
            let _ = writeln!(extra, "  <keyframe>\n{keys}  </keyframe>");
        }
    }
    match xml.rfind("</mujoco>") {
        Some(end) => format!("{}{extra}{}", &xml[..end], &xml[end..]),
        None => xml,
    }
}

/// `xml` with a site of random shape and size (large enough to hold a
/// body's geoms, sometimes) as the first child of most bodies.
fn with_sites(xml: &str, rng: &mut Rng) -> String {
    let r = |rng: &mut Rng, lo: f64, hi: f64| (rng.range(lo, hi) * 1e4).round() / 1e4;
    let mut out = String::with_capacity(xml.len() + 1024);
    for (k, line) in xml.lines().enumerate() {
        out.push_str(line);
        out.push('\n');
        let t = line.trim_start();
        let opens_body = t.starts_with("<body ") && t.ends_with('>') && !t.ends_with("/>");
        if !opens_body || !rng.chance(0.7) {
            continue;
        }
        let pad = &line[..line.len() - t.len()];
        let kind = ["sphere", "capsule", "ellipsoid", "cylinder", "box"][rng.below(5)];
        let size = match kind {
            "sphere" => v(&[r(rng, 0.05, 0.4)]),
            "capsule" | "cylinder" => v(&[r(rng, 0.05, 0.3), r(rng, 0.05, 0.3)]),
            _ => v(&[r(rng, 0.05, 0.4), r(rng, 0.05, 0.4), r(rng, 0.05, 0.4)]),
        };
        let pos = [r(rng, -0.1, 0.1), r(rng, -0.1, 0.1), r(rng, -0.1, 0.1)];
        let q = rng.quat().map(|x| (x * 1e4).round() / 1e4);
        let _ = writeln!(out, "{pad}  <site name=\"zone{k}\" type=\"{kind}\" size=\"{size}\" pos=\"{}\" quat=\"{}\"/>", v(&pos), v(&q));
    }
    out
}

/// Up to 16 sensors of random types on the scene's named objects (frame
/// sensors sometimes relative to another frame, some with a cutoff or noise).
fn random_sensors(rng: &mut Rng, scene: &mxt_compiler::scene::Scene) -> String {
    use mxt_compiler::scene::{JointType, SensorDataType, SensorTarget, SensorType};
    let named = |v: Vec<String>| v.into_iter().filter(|n| !n.is_empty()).collect::<Vec<_>>();
    let sites = named(scene.bodies.iter().flat_map(|b| b.sites.iter().map(|x| x.name.clone())).collect());
    let geoms = named(scene.bodies.iter().flat_map(|b| b.geoms.iter().map(|g| g.name.clone())).collect());
    let bodies = named(scene.bodies.iter().map(|b| b.name.clone()).collect());
    let actuators = named(scene.actuators.iter().map(|a| a.name.clone()).collect());
    let r = |rng: &mut Rng, lo: f64, hi: f64| (rng.range(lo, hi) * 1e4).round() / 1e4;
    let pick = |rng: &mut Rng, v: &[String]| v[rng.below(v.len())].clone();
    let frame = |rng: &mut Rng| -> (&'static str, String) {
        match rng.below(4) {
            0 if !sites.is_empty() => ("site", pick(rng, &sites)),
            1 if !geoms.is_empty() => ("geom", pick(rng, &geoms)),
            2 => ("xbody", pick(rng, &bodies)),
            _ => ("body", pick(rng, &bodies)),
        }
    };
    let mut out = String::new();
    for k in 0..1 + rng.below(16) {
        let kind = SensorType::ALL[rng.below(SensorType::ALL.len())];
        let object = match kind.target() {
            SensorTarget::Site => (!sites.is_empty()).then(|| format!(" site=\"{}\"", pick(rng, &sites))),
            SensorTarget::Body => Some(format!(" body=\"{}\"", pick(rng, &bodies))),
            SensorTarget::Actuator => (!actuators.is_empty()).then(|| format!(" actuator=\"{}\"", pick(rng, &actuators))),
            SensorTarget::Joint => {
                let ok: Vec<String> = scene
                    .joints()
                    .filter(|(_, j)| match kind {
                        SensorType::BallQuat | SensorType::BallAngVel => j.kind == JointType::Ball,
                        _ if kind.reads_limit() => j.limited && j.kind != JointType::Free,
                        _ => matches!(j.kind, JointType::Hinge | JointType::Slide),
                    })
                    .map(|(_, j)| j.name.clone())
                    .collect();
                (!ok.is_empty()).then(|| format!(" joint=\"{}\"", pick(rng, &ok)))
            }
            SensorTarget::Tendon => {
                let ok: Vec<String> = scene
                    .tendons
                    .iter()
                    .filter(|t| !t.name.is_empty() && (t.limited || !kind.reads_limit()))
                    .map(|t| t.name.clone())
                    .collect();
                (!ok.is_empty()).then(|| format!(" tendon=\"{}\"", pick(rng, &ok)))
            }
            SensorTarget::Frame => {
                let (t, name) = frame(rng);
                let mut a = format!(" objtype=\"{t}\" objname=\"{name}\"");
                if kind.takes_reference() && rng.chance(0.4) {
                    let (t, name) = frame(rng);
                    let _ = write!(a, " reftype=\"{t}\" refname=\"{name}\"");
                }
                Some(a)
            }
            SensorTarget::None => Some(String::new()),
        };
        let Some(mut attrs) = object else { continue };
        if rng.chance(0.5) {
            let _ = write!(attrs, " name=\"sensor{k}\"");
        }
        if rng.chance(0.2) {
            let _ = write!(attrs, " noise=\"{}\"", f(r(rng, 0.0, 0.1)));
        }
        let clampable = !matches!(kind.datatype(), SensorDataType::Axis | SensorDataType::Quaternion);
        if clampable && rng.chance(0.3) {
            let _ = write!(attrs, " cutoff=\"{}\"", f(r(rng, 0.05, 3.0)));
        }
        let _ = writeln!(out, "    <{}{attrs}/>", kind.keyword());
    }
    out
}

/// Up to 3 keyframes, each vector given (of the model's size) or left to MuJoCo's default.
fn random_keys(rng: &mut Rng, scene: &mxt_compiler::scene::Scene) -> String {
    use mxt_compiler::scene::JointType;
    let r = |rng: &mut Rng, lo: f64, hi: f64| (rng.range(lo, hi) * 1e4).round() / 1e4;
    let nv: usize = scene.joints().map(|(_, j)| j.kind.nv()).sum();
    let nu = scene.actuators.len();
    let nmocap = scene.bodies.iter().filter(|b| b.mocap).count();
    let mut out = String::new();
    for k in 0..rng.below(4) {
        let mut attrs = format!(" name=\"key{k}\"");
        if rng.chance(0.5) {
            let _ = write!(attrs, " time=\"{}\"", f(r(rng, 0.0, 2.0)));
        }
        if rng.chance(0.7) {
            // Joint by joint, so quaternions are unit and positions plausible.
            let mut q = Vec::new();
            for (_, j) in scene.joints() {
                match j.kind {
                    JointType::Free => {
                        q.extend([r(rng, -0.3, 0.3), r(rng, -0.3, 0.3), r(rng, 0.5, 1.5)]);
                        q.extend(rng.quat().map(|x| (x * 1e4).round() / 1e4));
                    }
                    JointType::Ball => q.extend(rng.quat().map(|x| (x * 1e4).round() / 1e4)),
                    JointType::Hinge => q.push(r(rng, -1.0, 1.0)),
                    JointType::Slide => q.push(r(rng, -0.2, 0.2)),
                }
            }
            if !q.is_empty() {
                let _ = write!(attrs, " qpos=\"{}\"", v(&q));
            }
        }
        if nv > 0 && rng.chance(0.6) {
            let qv: Vec<f64> = (0..nv).map(|_| r(rng, -0.5, 0.5)).collect();
            let _ = write!(attrs, " qvel=\"{}\"", v(&qv));
        }
        if nu > 0 && rng.chance(0.6) {
            let c: Vec<f64> = (0..nu).map(|_| r(rng, -1.0, 1.0)).collect();
            let _ = write!(attrs, " ctrl=\"{}\"", v(&c));
        }
        if nmocap > 0 && rng.chance(0.6) {
            let p: Vec<f64> = (0..3 * nmocap).map(|_| r(rng, -1.0, 1.0)).collect();
            let _ = write!(attrs, " mpos=\"{}\"", v(&p));
            // Not normalized: MuJoCo normalizes them.
            let q: Vec<f64> = (0..4 * nmocap).map(|_| r(rng, 0.1, 1.0)).collect();
            let _ = write!(attrs, " mquat=\"{}\"", v(&q));
        }
        let _ = writeln!(out, "    <key{attrs}/>");
    }
    out
}

struct Gen {
    rng: Rng,
    opts: GenOptions,
    nbodies: usize,
    njoints: usize,
    ngeoms: usize,
    /// Hinge and slide joints that actuators may drive.
    actuated: Vec<String>,
    /// `compiler angle="degree"`.
    degrees: bool,
}

fn f(x: f64) -> String {
    // Shortest text that parses back to the same double.
    format!("{x}")
}

fn v(xs: &[f64]) -> String {
    xs.iter().map(|&x| f(x)).collect::<Vec<_>>().join(" ")
}

impl Gen {
    fn r(&mut self, lo: f64, hi: f64) -> f64 {
        // Round to a few digits so the XML stays readable; both parsers see the same text.
        let x = self.rng.range(lo, hi);
        (x * 1e4).round() / 1e4
    }

    fn model(mut self, seed: u64) -> String {
        let mut out = String::new();
        self.degrees = self.rng.chance(0.3);
        let _ = writeln!(out, "<mujoco model=\"random_{seed}\">");
        let _ = writeln!(out, "  <compiler angle=\"{}\"/>", if self.degrees { "degree" } else { "radian" });
        let integrator = match self.opts.integrator {
            Some(i) => i,
            None => ["Euler", "implicitfast", "RK4"][self.rng.below(3)],
        };
        let timestep = if self.opts.gentle { self.r(0.001, 0.004) } else { self.r(0.001, 0.01) };
        let gravity = if self.rng.chance(0.5) { [0.0, 0.0, -9.81] } else { [self.r(-3.0, 3.0), self.r(-3.0, 3.0), self.r(-12.0, 0.0)] };
        let _ = writeln!(out, "  <option timestep=\"{}\" gravity=\"{}\" integrator=\"{integrator}\">", f(timestep), v(&gravity));
        let mut flags = String::new();
        if self.opts.disable_constraints {
            flags.push_str(" contact=\"disable\" limit=\"disable\"");
        }
        for flag in ["eulerdamp", "gravity", "spring", "damper", "clampctrl", "actuation"] {
            if self.rng.chance(0.06) {
                let _ = write!(flags, " {flag}=\"disable\"");
            }
        }
        let _ = writeln!(out, "    <flag{flags}/>");
        let _ = writeln!(out, "  </option>");
        if self.rng.chance(0.3) {
            // A default class exercises the readers' default resolution.
            let _ = writeln!(out, "  <default>");
            let _ = writeln!(out, "    <joint armature=\"{}\" damping=\"{}\"/>", f(self.r(0.0, 0.05)), f(self.r(0.0, 0.5)));
            let _ = writeln!(out, "    <geom density=\"{}\"/>", f(self.r(300.0, 2000.0)));
            let _ = writeln!(out, "  </default>");
        }
        let _ = writeln!(out, "  <worldbody>");
        if self.rng.chance(0.5) {
            let _ = writeln!(out, "    <geom name=\"floor\" type=\"plane\" size=\"5 5 0.1\"/>");
            self.ngeoms += 1;
        }
        let trees = 1 + self.rng.below(3);
        for _ in 0..trees {
            if self.nbodies >= self.opts.max_bodies {
                break;
            }
            self.body(&mut out, 1, 2);
        }
        let _ = writeln!(out, "  </worldbody>");
        let (tendons, tendon_acts) = if self.opts.tendons {
            self.tendons(&mut Rng::new(seed ^ TENDON_STREAM), !self.opts.disable_constraints)
        } else {
            (String::new(), String::new())
        };
        if !tendons.is_empty() {
            let _ = writeln!(out, "  <tendon>\n{tendons}  </tendon>");
        }
        let acts = self.actuators() + &tendon_acts;
        if !acts.is_empty() {
            let _ = writeln!(out, "  <actuator>\n{acts}  </actuator>");
        }
        let _ = writeln!(out, "</mujoco>");
        out
    }

    fn angle(&self, radians: f64) -> f64 {
        if self.degrees {
            (radians.to_degrees() * 1e4).round() / 1e4
        } else {
            radians
        }
    }

    /// A random orientation attribute (or none).
    fn orientation(&mut self) -> String {
        match self.rng.below(5) {
            0 => {
                let q = self.rng.quat();
                format!(" quat=\"{}\"", v(&q.map(|x| (x * 1e4).round() / 1e4)))
            }
            1 => {
                let a = self.rng.unit3().map(|x| (x * 1e3).round() / 1e3);
                let ang = self.r(-3.0, 3.0);
                let ang = self.angle(ang);
                format!(" axisangle=\"{} {}\"", v(&a), f(ang))
            }
            2 => {
                let e = [self.r(-3.0, 3.0), self.r(-3.0, 3.0), self.r(-3.0, 3.0)].map(|x| self.angle(x));
                format!(" euler=\"{}\"", v(&e))
            }
            3 => {
                let z = [self.r(-1.0, 1.0), self.r(-1.0, 1.0), self.r(0.1, 1.0)];
                format!(" zaxis=\"{}\"", v(&z))
            }
            _ => String::new(),
        }
    }

    fn body(&mut self, out: &mut String, depth: usize, indent: usize) {
        let pad = "  ".repeat(indent);
        let id = self.nbodies;
        self.nbodies += 1;
        let top = depth == 1;
        let pos = [self.r(-0.5, 0.5), self.r(-0.5, 0.5), self.r(-0.5, 0.5) + if top { 1.0 } else { 0.0 }];
        let mocap = top && self.rng.chance(0.08);
        let orient = self.orientation();
        let _ = writeln!(out, "{pad}<body name=\"b{id}\" pos=\"{}\"{orient}{}>", v(&pos), if mocap { " mocap=\"true\"" } else { "" });
        let inner = "  ".repeat(indent + 1);
        if !mocap {
            if top && self.rng.chance(0.45) {
                let name = format!("j{}", self.njoints);
                self.njoints += 1;
                if self.rng.chance(0.5) {
                    let _ = writeln!(out, "{inner}<freejoint name=\"{name}\"/>");
                } else {
                    let damp = if self.opts.gentle || self.rng.chance(0.3) { self.r(0.0, 0.3) } else { 0.0 };
                    let _ = writeln!(out, "{inner}<joint name=\"{name}\" type=\"free\" damping=\"{}\"/>", f(damp));
                }
            } else if !(top && self.rng.chance(0.15)) {
                self.joints(out, &inner);
            }
        }
        if self.rng.chance(0.2) {
            self.inertial(out, &inner);
        }
        let ngeom = 1 + self.rng.below(3);
        for _ in 0..ngeom {
            self.geom(out, &inner);
        }
        if self.rng.chance(0.3) {
            let _ =
                writeln!(out, "{inner}<site name=\"s{id}\" pos=\"{}\"/>", v(&[self.r(-0.1, 0.1), self.r(-0.1, 0.1), self.r(-0.1, 0.1)]));
        }
        if depth < self.opts.max_depth && !mocap {
            let nchild = self.rng.below(self.opts.max_children + 1);
            for _ in 0..nchild {
                if self.nbodies >= self.opts.max_bodies {
                    break;
                }
                self.body(out, depth + 1, indent + 1);
            }
        }
        let _ = writeln!(out, "{pad}</body>");
    }

    fn joints(&mut self, out: &mut String, pad: &str) {
        let n = 1 + self.rng.below(3);
        let mut dofs = 0;
        let mut rotated = false;
        let mut after_ball = false;
        for _ in 0..n {
            // A ball may be followed only by slides (MuJoCo's rule), and comes
            // before any hinge (a hinge then a ball about the same anchor is
            // redundant: singular inertia). At most 6 dofs per body.
            let mut kind = ["hinge", "hinge", "slide", "ball"][self.rng.below(4)];
            if after_ball && kind != "slide" {
                kind = "slide";
            }
            if rotated && kind == "ball" {
                kind = "hinge";
            }
            rotated |= kind == "hinge";
            let ndof = if kind == "ball" { 3 } else { 1 };
            if dofs + ndof > 6 {
                break;
            }
            dofs += ndof;
            after_ball |= kind == "ball";
            let name = format!("j{}", self.njoints);
            self.njoints += 1;
            let mut attrs = format!(" name=\"{name}\" type=\"{kind}\"");
            if self.rng.chance(0.6) {
                let _ = write!(attrs, " pos=\"{}\"", v(&[self.r(-0.1, 0.1), self.r(-0.1, 0.1), self.r(-0.1, 0.1)]));
            }
            if kind != "ball" {
                let axis = if self.rng.chance(0.3) {
                    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]][self.rng.below(3)]
                } else {
                    // Not normalized: the readers normalize.
                    [self.r(-1.0, 1.0), self.r(-1.0, 1.0), self.r(-1.0, 1.0) + 0.05]
                };
                let _ = write!(attrs, " axis=\"{}\"", v(&axis));
            }
            let stiff_max = if self.opts.gentle { 0.5 } else { 3.0 };
            if self.rng.chance(0.4) {
                let _ = write!(attrs, " stiffness=\"{}\"", f(self.r(0.0, stiff_max)));
            }
            if self.opts.gentle || self.rng.chance(0.5) {
                let _ = write!(attrs, " damping=\"{}\"", f(self.r(0.01, 0.5)));
            }
            if self.opts.gentle || self.rng.chance(0.5) {
                let _ = write!(attrs, " armature=\"{}\"", f(self.r(0.001, 0.1)));
            }
            if kind != "ball" {
                let hinge = kind == "hinge";
                let scale = |g: &Gen, x: f64| if hinge { g.angle(x) } else { x };
                if self.rng.chance(0.4) {
                    let x = self.r(-1.0, 1.0);
                    let _ = write!(attrs, " springref=\"{}\"", f(scale(self, x)));
                }
                if self.rng.chance(0.3) {
                    let x = self.r(-0.5, 0.5);
                    let _ = write!(attrs, " ref=\"{}\"", f(scale(self, x)));
                }
                if self.rng.chance(0.3) {
                    let (lo, hi) = (self.r(-1.5, -0.1), self.r(0.1, 1.5));
                    let _ = write!(attrs, " range=\"{} {}\"", f(scale(self, lo)), f(scale(self, hi)));
                }
                self.actuated.push(name.clone());
            }
            let _ = writeln!(out, "{pad}<joint{attrs}/>");
        }
    }

    fn inertial(&mut self, out: &mut String, pad: &str) {
        let mass = self.r(0.1, 3.0);
        let pos = [self.r(-0.1, 0.1), self.r(-0.1, 0.1), self.r(-0.1, 0.1)];
        if self.rng.chance(0.3) {
            // A positive definite full inertia: diagonal dominant.
            let d = [self.r(0.04, 0.06), self.r(0.04, 0.06), self.r(0.04, 0.06)];
            let o = [self.r(-0.003, 0.003), self.r(-0.003, 0.003), self.r(-0.003, 0.003)];
            let _ = writeln!(out, "{pad}<inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {}\"/>", v(&pos), f(mass), v(&d), v(&o));
        } else {
            // Triangle inequality: each principal moment below the sum of the others.
            let a = self.r(0.01, 0.1);
            let b = self.r(0.01, 0.1);
            let c = self.r((a - b).abs() + 0.001, a + b - 0.001);
            let orient = self.orientation();
            let _ = writeln!(out, "{pad}<inertial pos=\"{}\"{orient} mass=\"{}\" diaginertia=\"{}\"/>", v(&pos), f(mass), v(&[a, b, c]));
        }
    }

    fn geom(&mut self, out: &mut String, pad: &str) {
        let kind = ["sphere", "capsule", "ellipsoid", "cylinder", "box"][self.rng.below(5)];
        self.ngeoms += 1;
        let mut attrs = format!(" type=\"{kind}\"");
        let fromto = kind != "sphere" && self.rng.chance(0.35);
        if fromto {
            let a = [self.r(-0.2, 0.2), self.r(-0.2, 0.2), self.r(-0.2, 0.2)];
            let b = [a[0] + self.r(-0.3, 0.3), a[1] + self.r(-0.3, 0.3), a[2] + self.r(0.05, 0.3)];
            let size = match kind {
                "capsule" | "cylinder" => v(&[self.r(0.02, 0.1)]),
                _ => v(&[self.r(0.02, 0.1), self.r(0.02, 0.1)]),
            };
            let _ = write!(attrs, " fromto=\"{} {}\" size=\"{size}\"", v(&a), v(&b));
        } else {
            let size = match kind {
                "sphere" => vec![self.r(0.03, 0.2)],
                "capsule" | "cylinder" => vec![self.r(0.03, 0.1), self.r(0.03, 0.2)],
                _ => vec![self.r(0.03, 0.2), self.r(0.03, 0.2), self.r(0.03, 0.2)],
            };
            let pos = [self.r(-0.2, 0.2), self.r(-0.2, 0.2), self.r(-0.2, 0.2)];
            let orient = self.orientation();
            let _ = write!(attrs, " size=\"{}\" pos=\"{}\"{orient}", v(&size), v(&pos));
        }
        match self.rng.below(5) {
            0 => {
                let _ = write!(attrs, " mass=\"{}\"", f(self.r(0.05, 2.0)));
            }
            1 | 2 => {
                let _ = write!(attrs, " density=\"{}\"", f(self.r(200.0, 3000.0)));
            }
            _ => {}
        }
        let _ = writeln!(out, "{pad}<geom{attrs}/>");
    }

    /// `<tendon>` and the tendons' actuators (in `<actuator>` after the
    /// joints'), from their own stream `rng`, over the hinges and slides in
    /// `self.actuated`; `constraints`: limits and friction loss may be on.
    fn tendons(&self, rng: &mut Rng, constraints: bool) -> (String, String) {
        let (mut tendons, mut acts) = (String::new(), String::new());
        let joints = &self.actuated;
        if joints.is_empty() || rng.chance(0.3) {
            return (tendons, acts);
        }
        let r = |rng: &mut Rng, lo: f64, hi: f64| (rng.range(lo, hi) * 1e4).round() / 1e4;
        let n = 1 + rng.below(3);
        for t in 0..n {
            let mut attrs = String::new();
            if rng.chance(0.5) {
                let _ = write!(attrs, " stiffness=\"{}\"", f(r(rng, 0.0, if self.opts.gentle { 2.0 } else { 5.0 })));
                match rng.below(3) {
                    0 => {}
                    1 => {
                        let _ = write!(attrs, " springlength=\"{}\"", f(r(rng, -0.5, 0.5)));
                    }
                    _ => {
                        let lo = r(rng, -0.5, 0.2);
                        let _ = write!(attrs, " springlength=\"{} {}\"", f(lo), f(lo + r(rng, 0.0, 0.4)));
                    }
                }
            }
            if rng.chance(0.5) {
                let _ = write!(attrs, " damping=\"{}\"", f(r(rng, 0.0, 1.0)));
            }
            if constraints && rng.chance(0.4) {
                let _ = write!(attrs, " frictionloss=\"{}\"", f(r(rng, 0.01, 0.3)));
                if rng.chance(0.5) {
                    let _ = write!(attrs, " solreffriction=\"{} {}\"", f(r(rng, 0.01, 0.05)), f(r(rng, 0.5, 1.5)));
                }
            }
            if constraints && rng.chance(0.5) {
                let lo = r(rng, -0.6, -0.05);
                let _ = write!(attrs, " limited=\"true\" range=\"{} {}\"", f(lo), f(r(rng, 0.05, 0.6)));
                if rng.chance(0.4) {
                    let _ = write!(attrs, " margin=\"{}\"", f(r(rng, 0.0, 0.05)));
                }
                if rng.chance(0.5) {
                    let _ = write!(
                        attrs,
                        " solreflimit=\"{} {}\" solimplimit=\"{} {} {}\"",
                        f(r(rng, 0.01, 0.05)),
                        f(r(rng, 0.5, 1.5)),
                        f(r(rng, 0.5, 0.9)),
                        f(r(rng, 0.9, 0.99)),
                        f(r(rng, 0.001, 0.02))
                    );
                }
            }
            let _ = writeln!(tendons, "    <fixed name=\"t{t}\"{attrs}>");
            // Distinct joints in a random order, each with a random coefficient.
            let mut pool: Vec<&String> = joints.iter().collect();
            let k = 1 + rng.below(pool.len().min(4));
            for _ in 0..k {
                let j = pool.remove(rng.below(pool.len()));
                let coef = if rng.chance(0.3) { [1.0, -1.0, 0.5][rng.below(3)] } else { r(rng, -2.0, 2.0) };
                let _ = writeln!(tendons, "      <joint joint=\"{j}\" coef=\"{}\"/>", f(coef));
            }
            let _ = writeln!(tendons, "    </fixed>");
            if rng.chance(0.6) {
                let gear = f(r(rng, 0.3, 2.0));
                let _ = match rng.below(3) {
                    0 => writeln!(
                        acts,
                        "    <motor name=\"ta{t}\" tendon=\"t{t}\" gear=\"{gear}\" ctrllimited=\"true\" ctrlrange=\"-1 1\"/>"
                    ),
                    1 => writeln!(
                        acts,
                        "    <position name=\"ta{t}\" tendon=\"t{t}\" kp=\"{}\" kv=\"{}\"/>",
                        f(r(rng, 0.1, 2.0)),
                        f(r(rng, 0.0, 0.3))
                    ),
                    _ => writeln!(
                        acts,
                        "    <general name=\"ta{t}\" tendon=\"t{t}\" gear=\"{gear}\" biastype=\"affine\" biasprm=\"0 {} {}\"/>",
                        f(r(rng, -1.0, 0.0)),
                        f(r(rng, -0.5, 0.0))
                    ),
                };
            }
        }
        (tendons, acts)
    }

    /// `<equality>` joint and tendon couplings (from the tendons' stream):
    /// over the hinges and slides in `self.actuated` and the `ntendons` tendons.
    fn equalities(&self, rng: &mut Rng, ntendons: usize) -> String {
        let mut out = String::new();
        let r = |rng: &mut Rng, lo: f64, hi: f64| (rng.range(lo, hi) * 1e4).round() / 1e4;
        for e in 0..rng.below(3) {
            let joint = ntendons == 0 || rng.chance(0.5);
            let (tag, a1, a2, pool): (&str, &str, &str, Vec<String>) = if joint {
                ("joint", "joint1", "joint2", self.actuated.clone())
            } else {
                ("tendon", "tendon1", "tendon2", (0..ntendons).map(|t| format!("t{t}")).collect())
            };
            if pool.len() < 2 {
                continue;
            }
            let i = rng.below(pool.len());
            let mut attrs = format!(" name=\"eq{e}\" {a1}=\"{}\"", pool[i]);
            if rng.chance(0.7) {
                let j = (i + 1 + rng.below(pool.len() - 1)) % pool.len();
                let _ = write!(attrs, " {a2}=\"{}\"", pool[j]);
            }
            if rng.chance(0.6) {
                let c: Vec<f64> = (0..5).map(|k| if k < 3 || rng.chance(0.3) { r(rng, -0.5, 0.5) } else { 0.0 }).collect();
                let _ = write!(attrs, " polycoef=\"{}\"", v(&c));
            }
            if rng.chance(0.5) {
                let _ = write!(attrs, " solref=\"{} {}\"", f(r(rng, 0.01, 0.05)), f(r(rng, 0.5, 1.5)));
            }
            if rng.chance(0.2) {
                attrs.push_str(" active=\"false\"");
            }
            let _ = writeln!(out, "    <{tag}{attrs}/>");
        }
        out
    }

    fn actuators(&mut self) -> String {
        let mut out = String::new();
        let joints = std::mem::take(&mut self.actuated);
        for (k, joint) in joints.iter().enumerate() {
            if !self.rng.chance(0.6) {
                continue;
            }
            let name = format!("a{k}");
            let mut common = String::new();
            if self.rng.chance(0.6) {
                let lo = self.r(-2.0, -0.2);
                let hi = self.r(0.2, 2.0);
                let _ = write!(common, " ctrllimited=\"true\" ctrlrange=\"{} {}\"", f(lo), f(hi));
            }
            if self.rng.chance(0.3) {
                let lo = self.r(-3.0, -0.5);
                let hi = self.r(0.5, 3.0);
                let _ = write!(common, " forcelimited=\"true\" forcerange=\"{} {}\"", f(lo), f(hi));
            }
            let gear = if self.rng.chance(0.5) { 1.0 } else { self.r(-3.0, 3.0) };
            let _ = write!(common, " gear=\"{}\"", f(gear));
            match self.rng.below(4) {
                0 | 1 => {
                    let _ = writeln!(out, "    <motor name=\"{name}\" joint=\"{joint}\"{common}/>");
                }
                2 => {
                    let kp = self.r(0.1, if self.opts.gentle { 2.0 } else { 10.0 });
                    let kv = if self.rng.chance(0.5) { format!(" kv=\"{}\"", f(self.r(0.0, 0.5))) } else { String::new() };
                    let _ = writeln!(out, "    <position name=\"{name}\" joint=\"{joint}\" kp=\"{}\"{kv}{common}/>", f(kp));
                }
                _ => {
                    let affine_gain = self.rng.chance(0.5);
                    let gain = if affine_gain {
                        format!(
                            " gaintype=\"affine\" gainprm=\"{} {} {}\"",
                            f(self.r(0.2, 2.0)),
                            f(self.r(-0.5, 0.5)),
                            f(self.r(-0.3, 0.0))
                        )
                    } else {
                        format!(" gaintype=\"fixed\" gainprm=\"{}\"", f(self.r(0.2, 2.0)))
                    };
                    let bias = format!(
                        " biastype=\"affine\" biasprm=\"{} {} {}\"",
                        f(self.r(-0.5, 0.5)),
                        f(self.r(-2.0, 0.0)),
                        f(self.r(-0.5, 0.0))
                    );
                    let _ = writeln!(out, "    <general name=\"{name}\" joint=\"{joint}\"{gain}{bias}{common}/>");
                }
            }
        }
        out
    }
}

/// A random model with contacts and constraint rows (for the constraint
/// parity tests): a floor plane and up to 5 trees of spheres, capsules and
/// boxes, each tree a free body or a hinged (sometimes slide or ball) chain
/// standing on the floor; limits with random margins, friction loss,
/// condim 1/3/4/6, random friction, solref (both formats), solimp, solmix,
/// priority, margin and gap per geom, random joint solref/solimp for limits
/// and friction loss, either cone, a random impratio, sometimes the
/// override flag or refsafe off. Boxes do not collide with boxes
/// (`contype` 2), so every candidate pair has an exact collider.
pub fn random_contact_mjcf(seed: u64) -> String {
    random_contact_mjcf_with(seed, true)
}

/// As [`random_contact_mjcf`]; without `tendons`, no tendons, tendon
/// actuators or equalities (for backends that have none), the rest of the
/// model unchanged.
pub fn random_contact_mjcf_with(seed: u64, tendons: bool) -> String {
    random_contact_mjcf_opts(seed, &GenOptions { tendons, ..GenOptions::default() })
}

/// As [`random_contact_mjcf`] with `opts.tendons`, `opts.sensors` and
/// `opts.keyframes` (its other options are the contact models' own).
pub fn random_contact_mjcf_opts(seed: u64, opts: &GenOptions) -> String {
    let mut g = Gen {
        rng: Rng::derived(seed, "contact"),
        opts: GenOptions { tendons: opts.tendons, ..GenOptions::default() },
        nbodies: 0,
        njoints: 0,
        ngeoms: 0,
        actuated: Vec::new(),
        degrees: false,
    };
    let xml = g.contact_model(seed);
    with_sensors_and_keys(xml, seed, opts)
}

impl Gen {
    fn solref(&mut self) -> String {
        if self.rng.chance(0.2) {
            format!("{} {}", f(-self.r(500.0, 5000.0)), f(-self.r(5.0, 60.0)))
        } else {
            format!("{} {}", f(self.r(0.002, 0.05)), f(self.r(0.3, 1.5)))
        }
    }

    fn solimp(&mut self) -> String {
        let dmin = self.r(0.5, 0.95);
        let dmax = self.r(dmin, 0.999);
        let width = self.r(0.0005, 0.05);
        let mid = self.r(0.1, 0.9);
        let power = [1.0, 2.0, self.r(1.0, 4.0)][self.rng.below(3)];
        v(&[dmin, dmax, width, mid, power])
    }

    fn contact_attrs(&mut self) -> String {
        let mut a = String::new();
        let condim = [1, 3, 3, 4, 6][self.rng.below(5)];
        let _ = write!(a, " condim=\"{condim}\" friction=\"{}\"", v(&[self.r(0.2, 1.5), self.r(0.001, 0.05), self.r(0.0001, 0.01)]));
        if self.rng.chance(0.5) {
            let sr = self.solref();
            let _ = write!(a, " solref=\"{sr}\"");
        }
        if self.rng.chance(0.5) {
            let si = self.solimp();
            let _ = write!(a, " solimp=\"{si}\"");
        }
        if self.rng.chance(0.3) {
            let _ = write!(a, " solmix=\"{}\"", f(self.r(0.1, 3.0)));
        }
        if self.rng.chance(0.2) {
            let _ = write!(a, " priority=\"{}\"", self.rng.below(3));
        }
        if self.rng.chance(0.3) {
            let _ = write!(a, " margin=\"{}\"", f(self.r(0.0, 0.02)));
        }
        if self.rng.chance(0.2) {
            let _ = write!(a, " gap=\"{}\"", f(self.r(0.0, 0.01)));
        }
        a
    }

    fn joint_constraint_attrs(&mut self, kind: &str) -> String {
        let mut a = String::new();
        if self.rng.chance(0.6) {
            let range = if kind == "ball" {
                format!("0 {}", f(self.r(0.1, 0.8)))
            } else if kind == "slide" {
                format!("{} {}", f(self.r(-0.1, -0.01)), f(self.r(0.01, 0.1)))
            } else {
                format!("{} {}", f(self.r(-0.6, -0.05)), f(self.r(0.05, 0.6)))
            };
            let _ = write!(a, " limited=\"true\" range=\"{range}\"");
            if self.rng.chance(0.4) {
                let _ = write!(a, " margin=\"{}\"", f(self.r(0.0, 0.1)));
            }
            if self.rng.chance(0.5) {
                let sr = self.solref();
                let _ = write!(a, " solreflimit=\"{sr}\"");
            }
            if self.rng.chance(0.5) {
                let si = self.solimp();
                let _ = write!(a, " solimplimit=\"{si}\"");
            }
        }
        if self.rng.chance(0.4) {
            let _ = write!(a, " frictionloss=\"{}\"", f(self.r(0.01, 0.5)));
            if self.rng.chance(0.5) {
                let sr = self.solref();
                let _ = write!(a, " solreffriction=\"{sr}\"");
            }
            if self.rng.chance(0.5) {
                let si = self.solimp();
                let _ = write!(a, " solimpfriction=\"{si}\"");
            }
        }
        if self.rng.chance(0.5) {
            let _ = write!(a, " damping=\"{}\"", f(self.r(0.01, 0.5)));
        }
        if self.rng.chance(0.5) {
            let _ = write!(a, " armature=\"{}\"", f(self.r(0.001, 0.05)));
        }
        a
    }

    fn contact_geom(&mut self, out: &mut String, pad: &str) {
        let kind = ["sphere", "capsule", "box"][self.rng.below(3)];
        let size = match kind {
            "sphere" => v(&[self.r(0.04, 0.15)]),
            "capsule" => v(&[self.r(0.03, 0.08), self.r(0.05, 0.2)]),
            _ => v(&[self.r(0.04, 0.15), self.r(0.04, 0.15), self.r(0.04, 0.15)]),
        };
        let pos = [self.r(-0.05, 0.05), self.r(-0.05, 0.05), self.r(-0.05, 0.05)];
        let orient = self.orientation();
        let coll = if kind == "box" { " contype=\"2\" conaffinity=\"1\"" } else { "" };
        let attrs = self.contact_attrs();
        let _ = writeln!(out, "{pad}<geom type=\"{kind}\" size=\"{size}\" pos=\"{}\"{orient}{coll}{attrs}/>", v(&pos));
        self.ngeoms += 1;
    }

    fn contact_model(&mut self, seed: u64) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "<mujoco model=\"random_contact_{seed}\">");
        let cone = if self.rng.chance(0.5) { "pyramidal" } else { "elliptic" };
        let impratio = if self.rng.chance(0.4) { 1.0 } else { self.r(0.5, 5.0) };
        let timestep = self.r(0.002, 0.006);
        let _ = writeln!(out, "  <option timestep=\"{}\" cone=\"{cone}\" impratio=\"{}\"", f(timestep), f(impratio));
        let mut flags = String::new();
        if self.rng.chance(0.15) {
            let _ = write!(
                out,
                "          o_margin=\"{}\" o_solref=\"{}\" o_solimp=\"{}\" o_friction=\"{}\"",
                f(self.r(0.0, 0.01)),
                self.solref(),
                self.solimp(),
                v(&[self.r(0.3, 1.2), self.r(0.3, 1.2), self.r(0.001, 0.02), self.r(0.0001, 0.001), self.r(0.0001, 0.001)])
            );
            flags.push_str(" override=\"enable\"");
        }
        if self.rng.chance(0.15) {
            flags.push_str(" refsafe=\"disable\"");
        }
        let _ = writeln!(out, "  >\n    <flag{flags}/>\n  </option>");
        let _ = writeln!(out, "  <worldbody>");
        let floor = self.contact_attrs();
        let _ = writeln!(out, "    <geom name=\"floor\" type=\"plane\" size=\"5 5 0.1\"{floor}/>");
        self.ngeoms += 1;
        let trees = 1 + self.rng.below(5);
        for t in 0..trees {
            let id = self.nbodies;
            self.nbodies += 1;
            let x = 0.6 * t as f64 - 1.2;
            let free = self.rng.chance(0.5);
            let z = if free { self.r(0.05, 0.3) } else { self.r(0.1, 0.4) };
            let orient = self.orientation();
            let _ = writeln!(out, "    <body name=\"b{id}\" pos=\"{} {} {}\"{orient}>", f(x), f(self.r(-0.2, 0.2)), f(z));
            if free {
                let _ = writeln!(out, "      <freejoint name=\"j{}\"/>", self.njoints);
                self.njoints += 1;
            } else {
                let kind = ["hinge", "hinge", "slide", "ball"][self.rng.below(4)];
                let axis = if kind == "ball" {
                    String::new()
                } else {
                    format!(" axis=\"{}\"", v(&self.rng.unit3().map(|x| (x * 1e3).round() / 1e3)))
                };
                let attrs = self.joint_constraint_attrs(kind);
                let name = format!("j{}", self.njoints);
                self.njoints += 1;
                let _ = writeln!(out, "      <joint name=\"{name}\" type=\"{kind}\"{axis}{attrs}/>");
                if kind != "ball" {
                    self.actuated.push(name);
                }
            }
            let ngeom = 1 + self.rng.below(2);
            for _ in 0..ngeom {
                self.contact_geom(&mut out, "      ");
            }
            // A hinged child, down towards the floor.
            if self.rng.chance(0.6) {
                let cid = self.nbodies;
                self.nbodies += 1;
                let _ = writeln!(out, "      <body name=\"b{cid}\" pos=\"{} 0 {}\">", f(self.r(0.1, 0.25)), f(-self.r(0.0, 0.15)));
                let kind = if self.rng.chance(0.2) { "ball" } else { "hinge" };
                let axis = if kind == "ball" {
                    String::new()
                } else {
                    format!(" axis=\"{}\"", v(&self.rng.unit3().map(|x| (x * 1e3).round() / 1e3)))
                };
                let attrs = self.joint_constraint_attrs(kind);
                let name = format!("j{}", self.njoints);
                self.njoints += 1;
                let _ = writeln!(out, "        <joint name=\"{name}\" type=\"{kind}\"{axis}{attrs}/>");
                if kind != "ball" {
                    self.actuated.push(name);
                }
                self.contact_geom(&mut out, "        ");
                let _ = writeln!(out, "      </body>");
            }
            let _ = writeln!(out, "    </body>");
        }
        let _ = writeln!(out, "  </worldbody>");
        let mut stream = Rng::new(seed ^ TENDON_STREAM);
        let (tendons, tendon_acts) = if self.opts.tendons { self.tendons(&mut stream, true) } else { (String::new(), String::new()) };
        if !tendons.is_empty() {
            let _ = writeln!(out, "  <tendon>\n{tendons}  </tendon>");
        }
        let equalities = if self.opts.tendons { self.equalities(&mut stream, tendons.matches("<fixed").count()) } else { String::new() };
        if !equalities.is_empty() {
            let _ = writeln!(out, "  <equality>\n{equalities}  </equality>");
        }
        let joints = std::mem::take(&mut self.actuated);
        if !joints.is_empty() || !tendon_acts.is_empty() {
            let _ = writeln!(out, "  <actuator>");
            for (k, j) in joints.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "    <motor name=\"a{k}\" joint=\"{j}\" gear=\"{}\" ctrllimited=\"true\" ctrlrange=\"-1 1\"/>",
                    f(self.r(0.5, 3.0))
                );
            }
            out.push_str(&tendon_acts);
            let _ = writeln!(out, "  </actuator>");
        }
        let _ = writeln!(out, "</mujoco>");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_text_other_seed_other_text() {
        assert_eq!(random_mjcf(7), random_mjcf(7));
        assert_ne!(random_mjcf(7), random_mjcf(8));
    }

    #[test]
    fn models_are_well_formed_xml_with_bodies() {
        for seed in 0..50 {
            let xml = random_mjcf(seed);
            let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("seed {seed}: {e}\n{xml}"));
            assert!(doc.descendants().any(|n| n.has_tag_name("body")), "seed {seed}");
        }
    }

    #[test]
    fn sensors_and_keys_leave_the_rest_of_the_model_as_it_was() {
        let opts = GenOptions { sensors: true, keyframes: true, ..GenOptions::default() };
        let (mut sensors, mut keys) = (0, 0);
        for seed in 0..60 {
            for (plain, with) in [
                (random_mjcf(seed), random_mjcf_with(seed, &opts)),
                (random_contact_mjcf(seed), random_contact_mjcf_opts(seed, &GenOptions { tendons: true, ..opts.clone() })),
            ] {
                // Without the added sites, sensors and keyframes, the text is the same.
                let kept: Vec<&str> = with
                    .lines()
                    .filter(|l| !l.contains("<site name=\"zone"))
                    .take_while(|l| !l.contains("<sensor>") && !l.contains("<keyframe>"))
                    .chain(["</mujoco>"])
                    .collect();
                assert_eq!(kept.join("\n") + "\n", plain, "seed {seed}");
                let scene = mxt_compiler::mjcf::read_mjcf_str(&with, "random").unwrap_or_else(|e| panic!("seed {seed}: {e}\n{with}"));
                mxt_sim::Model::from_scene(&scene).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
                sensors += scene.sensors.len();
                keys += scene.keyframes.len();
            }
        }
        assert!(sensors > 500 && keys > 100, "sensors {sensors}, keyframes {keys}");
    }

    #[test]
    fn most_models_have_tendons_that_mxt_reads() {
        let mut with = [0, 0];
        for seed in 0..100 {
            for (k, xml) in [random_mjcf(seed), random_contact_mjcf(seed)].iter().enumerate() {
                if xml.contains("<tendon>") {
                    with[k] += 1;
                    let scene = mxt_compiler::mjcf::read_mjcf_str(xml, "random").unwrap_or_else(|e| panic!("seed {seed}: {e}\n{xml}"));
                    assert!(!scene.tendons.is_empty(), "seed {seed}");
                    mxt_sim::Model::from_scene(&scene).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
                }
            }
        }
        assert!(with.iter().all(|&n| n >= 50), "models with tendons: {with:?}");
    }
}
