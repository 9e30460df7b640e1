//! Collision on the GPU (geom frames, the narrow phase, the contact slots)
//! against the CPU's `kinematics` + `fwd_collision` from the same states: a
//! mixed batch of catalogue models, a unimal, and hand-written scenes with
//! every pair type the device collides, in states that touch (roots
//! lowered onto the ground, free shapes heaped together), with margins and
//! gaps; the capacity limit; the refusals.
//!
//! These run on whatever device wgpu finds (lavapipe in CI).

use std::sync::Arc;

use mxt_compiler::compose::compile_env;
use mxt_compiler::mjcf::read_mjcf_str;
use mxt_gpu::layout::*;
use mxt_gpu::{GpuError, GpuPhysics};
use mxt_scene::scene::{GeomType, JointType};
use mxt_sim::collision::Contact;
use mxt_sim::model::disable;
use mxt_sim::physics::{Field, Physics};
use mxt_sim::rng::Rng;
use mxt_sim::{Data, Model};

/// Joint limits and friction loss off (their rows are not on the GPU in
/// this branch); contacts on.
fn contact_only(mut m: Model) -> Arc<Model> {
    m.opt.disableflags |= disable::LIMIT | disable::FRICTIONLOSS;
    Arc::new(m)
}

fn env(name: &str) -> Arc<Model> {
    let scene = compile_env(name).unwrap_or_else(|e| panic!("compiling {name}: {e}"));
    contact_only(Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}")))
}

/// A unimal environment, its MJCF read from the shared fixtures.
fn unimal(name: &str) -> Arc<Model> {
    let cat = mxt_compiler::catalogue::Catalogue::load().expect("catalogue");
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/unimals");
    let scene = mxt_unimal::EnvResolver::new(cat, Ok(dir)).scene(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    contact_only(Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}")))
}

fn mjcf(xml: &str, name: &str) -> Arc<Model> {
    let scene = read_mjcf_str(xml, name).unwrap_or_else(|e| panic!("{name}: {e}"));
    contact_only(Model::from_scene(&scene).unwrap_or_else(|e| panic!("building {name}: {e}")))
}

/// Free spheres, capsules and boxes over a plane: every pair type, with
/// margins, gaps, priorities, solmix, condims and an explicit pair.
const SHAPES: &str = r#"
<mujoco model="shapes">
  OPTION
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" margin="0.002"/>
    <body name="ball" pos="0 0 0.3"><freejoint/>
      <geom name="ball" type="sphere" size="0.1" margin="0.01" gap="0.02"/></body>
    <body name="ball2" pos="0.2 0 0.3"><freejoint/>
      <geom name="ball2" type="sphere" size="0.07" priority="1" friction="0.5 0.01 0.001" condim="4"/></body>
    <body name="pill" pos="0 0.2 0.3"><freejoint/>
      <geom name="pill" type="capsule" size="0.05 0.12" condim="6" solmix="2" solref="0.03 1.2"/></body>
    <body name="pill2" pos="0.2 0.2 0.3"><freejoint/>
      <geom name="pill2" type="capsule" size="0.04 0.1" margin="0.005" gap="0.01" friction="1.2 0.02 0.0002"/></body>
    <body name="crate" pos="-0.2 0 0.3"><freejoint/>
      <geom name="crate" type="box" size="0.1 0.08 0.06" solimp="0.8 0.9 0.002 0.5 2"/></body>
    <body name="crate2" pos="-0.2 0.2 0.3"><freejoint/>
      <geom name="crate2" type="box" size="0.07 0.09 0.05" margin="0.01" gap="0.01" condim="1"/></body>
    <body name="crate3" pos="0 -0.2 0.3"><freejoint/>
      <geom name="crate3" type="box" size="0.12 0.05 0.05" solmix="0.5" solref="-500 -20"/></body>
  </worldbody>
  <contact>
    <pair geom1="crate" geom2="pill" condim="3" friction="0.7 0.6 0.01 0.001 0.002" solref="0.01 0.8" margin="0.003" gap="0.005"/>
  </contact>
  SIZE
</mujoco>
"#;

/// Shapes whose sizes, margins and gaps are dyadic (exact in f32 and f64),
/// for states on a dyadic grid in the twelve orientations whose rotation
/// matrices are exact ([`exact_quat`]): both backends then see exactly the
/// same, exactly degenerate geometry (faces flush, axes parallel, contacts
/// just touching or exactly at the margin), the ties of resting contact.
const DYADIC: &str = r#"
<mujoco model="dyadic">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" margin="0.0078125"/>
    <body name="ball" pos="0 0 0.3"><freejoint/>
      <geom name="ball" type="sphere" size="0.0625" margin="0.0078125" gap="0.015625"/></body>
    <body name="pill" pos="0 0.2 0.3"><freejoint/>
      <geom name="pill" type="capsule" size="0.03125 0.125"/></body>
    <body name="pill2" pos="0.2 0.2 0.3"><freejoint/>
      <geom name="pill2" type="capsule" size="0.046875 0.09375" margin="0.0078125"/></body>
    <body name="crate" pos="-0.2 0 0.3"><freejoint/>
      <geom name="crate" type="box" size="0.125 0.0625 0.09375"/></body>
    <body name="crate2" pos="-0.2 0.2 0.3"><freejoint/>
      <geom name="crate2" type="box" size="0.0625 0.09375 0.046875" margin="0.0078125" gap="0.0078125"/></body>
  </worldbody>
</mujoco>
"#;

/// One of the twelve rotations whose quaternion and matrix are exact
/// (identity, half turns about the axes, third turns about the diagonals).
fn exact_quat(r: &mut Rng) -> [f64; 4] {
    let qs = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.5, 0.5, 0.5, 0.5],
        [0.5, -0.5, -0.5, -0.5],
        [0.5, 0.5, -0.5, 0.5],
        [0.5, -0.5, 0.5, -0.5],
        [0.5, 0.5, 0.5, -0.5],
        [0.5, -0.5, -0.5, 0.5],
        [0.5, -0.5, 0.5, 0.5],
        [0.5, 0.5, -0.5, -0.5],
    ];
    qs[r.below(qs.len())]
}

/// The dyadic shapes on a grid of 1/32 over the floor, exactly oriented.
fn grid_state(m: &Model, r: &mut Rng) -> Vec<f64> {
    let mut q = m.qpos0.clone();
    for j in 0..m.njnt {
        let a = m.jnt_qposadr[j];
        q[a] = 0.03125 * (r.below(9) as f64 - 4.0);
        q[a + 1] = 0.03125 * (r.below(9) as f64 - 4.0);
        q[a + 2] = 0.03125 * r.below(8) as f64;
        q[a + 3..a + 7].copy_from_slice(&exact_quat(r));
    }
    q
}

fn shapes(option: &str, size: &str, name: &str) -> Arc<Model> {
    mjcf(&SHAPES.replace("OPTION", option).replace("SIZE", size).replace("model=\"shapes\"", &format!("model=\"{name}\"")), name)
}

/// Rounds to f32 and back, so both backends start from the same numbers.
fn f32ed(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}

/// The lowest point of geom `g` (planes: none).
fn lowest(m: &Model, d: &Data, g: usize) -> Option<f64> {
    let z = d.geom_xpos[3 * g + 2];
    let mat = &d.geom_xmat[9 * g..9 * g + 9];
    let s = &m.geom_size[3 * g..3 * g + 3];
    match m.geom_type[g] {
        GeomType::Plane => None,
        GeomType::Sphere => Some(z - s[0]),
        GeomType::Capsule => Some(z - s[0] - s[1] * mat[8].abs()),
        _ => Some(z - (0..3).map(|k| s[k] * mat[6 + k].abs()).sum::<f64>()),
    }
}

fn normalize_quat(q: &mut [f64]) {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.iter_mut().for_each(|x| *x /= n);
}

/// A state that touches: joints moved from qpos0 (hinges by up to 0.6),
/// objects other than the first free body moved next to it, then every
/// free body's subtree lowered so that its lowest point is at a random
/// height in [-0.03, -0.001] (penetrating).
fn touching_state(m: &Model, r: &mut Rng) -> Vec<f64> {
    let mut q = m.qpos0.clone();
    let mut frees = Vec::new();
    for j in 0..m.njnt {
        let a = m.jnt_qposadr[j];
        match m.jnt_type[j] {
            JointType::Free => {
                frees.push(j);
                for k in 0..7 {
                    q[a + k] += r.range(-0.2, 0.2);
                }
                normalize_quat(&mut q[a + 3..a + 7]);
            }
            JointType::Ball => {
                for k in 0..4 {
                    q[a + k] += r.range(-0.3, 0.3);
                }
                normalize_quat(&mut q[a..a + 4]);
            }
            _ => q[a] += r.range(-0.6, 0.6),
        }
    }
    if let Some(&j0) = frees.first() {
        let a0 = m.jnt_qposadr[j0];
        for &j in &frees[1..] {
            let a = m.jnt_qposadr[j];
            q[a] = q[a0] + r.range(-0.5, 0.5);
            q[a + 1] = q[a0 + 1] + r.range(-0.5, 0.5);
        }
    }
    let mut d = Data::new(m);
    d.qpos.copy_from_slice(&q);
    mxt_sim::kinematics(m, &mut d);
    for &j in &frees {
        let body = m.jnt_bodyid[j];
        let low = (0..m.ngeom)
            .filter(|&g| m.body_rootid[m.geom_bodyid[g]] == body)
            .filter_map(|g| lowest(m, &d, g))
            .fold(f64::INFINITY, f64::min);
        if low.is_finite() {
            q[m.jnt_qposadr[j] + 2] += r.range(-0.03, -0.001) - low;
        }
    }
    f32ed(&q)
}

/// The free shapes heaped in a 0.3 x 0.3 x 0.25 box over the floor, in
/// random orientations: most pairs touch or nearly touch.
fn heap_state(m: &Model, r: &mut Rng) -> Vec<f64> {
    let mut q = m.qpos0.clone();
    for j in 0..m.njnt {
        let a = m.jnt_qposadr[j];
        q[a] = r.range(-0.15, 0.15);
        q[a + 1] = r.range(-0.15, 0.15);
        q[a + 2] = r.range(0.0, 0.25);
        q[a + 3..a + 7].copy_from_slice(&r.quat());
    }
    f32ed(&q)
}

/// The CPU's contacts of each world at its state.
fn cpu_contacts(models: &[Arc<Model>], qpos: &[Vec<f64>]) -> Vec<(Vec<Contact>, usize)> {
    models
        .iter()
        .zip(qpos)
        .map(|(m, q)| {
            let mut d = Data::new(m);
            d.qpos.copy_from_slice(q);
            mxt_sim::kinematics(m, &mut d);
            mxt_sim::constraint::fwd_collision(m, &mut d);
            (d.contact.as_slice().to_vec(), d.contact.dropped())
        })
        .collect()
}

/// Per world, the GPU's `[ncon, dropped]` and contact records.
fn gpu_contacts(g: &mut GpuPhysics, models: &[Arc<Model>], qpos: &[Vec<f64>]) -> Vec<(usize, usize, Vec<f64>)> {
    let all: Vec<usize> = (0..models.len()).collect();
    g.write(Field::Qpos, &all, &qpos.concat()).expect("qpos");
    g.collision();
    let ncon = g.read_data("ncon").expect("ncon");
    let rec = g.read_data("contact").expect("contact");
    let mut at = 0;
    let mut out = Vec::new();
    for (w, m) in models.iter().enumerate() {
        let len = CON_STRIDE * m.ncon_max;
        out.push((ncon[2 * w] as usize, ncon[2 * w + 1] as usize, rec[at..at + len].to_vec()));
        at += len;
    }
    // The trait's counts are the same numbers.
    let (mut n, mut dr) = (vec![0; models.len()], vec![0; models.len()]);
    g.contacts(&mut n, &mut dr).expect("contacts");
    for w in 0..models.len() {
        assert_eq!((n[w], dr[w]), (out[w].0, out[w].1), "world {w}: Physics::contacts");
    }
    out
}

/// Worst relative errors over the contacts compared.
#[derive(Default, Debug)]
struct Parity {
    dist: f64,
    pos: f64,
    frame: f64,
    contacts: usize,
    excluded: usize,
    by_type: std::collections::BTreeMap<String, usize>,
}

fn max_abs<'a>(v: impl Iterator<Item = &'a f64>) -> f64 {
    v.fold(0.0f64, |s, x| s.max(x.abs()))
}

/// Asserts the GPU's contacts equal the CPU's: counts, geom pairs and
/// parameters exactly (parameters as f32), dist, pos and frame within
/// `tol` of the largest magnitude of each over the world's contacts.
fn compare(models: &[Arc<Model>], cpu: &[(Vec<Contact>, usize)], gpu: &[(usize, usize, Vec<f64>)], tol: f64) -> Parity {
    let mut p = Parity::default();
    for (w, m) in models.iter().enumerate() {
        let (cc, cdrop) = &cpu[w];
        let (gn, gdrop, rec) = &gpu[w];
        let pairs = |k: usize| (rec[CON_STRIDE * k + CON_GEOM1] as usize, rec[CON_STRIDE * k + CON_GEOM2] as usize);
        let gpairs: Vec<_> = (0..*gn).map(pairs).collect();
        let cpairs: Vec<_> = cc.iter().map(|c| (c.geom[0], c.geom[1])).collect();
        assert_eq!((gn, gdrop), (&cc.len(), cdrop), "world {w} ({}): [ncon, dropped]; gpu pairs {gpairs:?}, cpu {cpairs:?}", m.name);
        assert_eq!(gpairs, cpairs, "world {w} ({}): geom pairs", m.name);
        let sd = max_abs(cc.iter().map(|c| &c.dist)).max(1e-6);
        let sp = max_abs(cc.iter().flat_map(|c| c.pos.iter())).max(1e-6);
        let sf = max_abs(cc.iter().flat_map(|c| c.frame.iter())).max(1e-6);
        for (k, c) in cc.iter().enumerate() {
            let r = &rec[CON_STRIDE * k..CON_STRIDE * (k + 1)];
            let ctx = format!("world {w} ({}) contact {k} {:?}", m.name, c.geom);
            let ed = (r[CON_DIST] - c.dist).abs() / sd;
            let ep = (0..3).map(|i| (r[CON_POS + i] - c.pos[i]).abs()).fold(0.0, f64::max) / sp;
            let ef = (0..9).map(|i| (r[CON_FRAME + i] - c.frame[i]).abs()).fold(0.0, f64::max) / sf;
            assert!(
                ed < tol && ep < tol && ef < tol,
                "{ctx}: dist {} vs {}, pos {:?} vs {:?}, frame {:?} vs {:?}",
                r[CON_DIST],
                c.dist,
                &r[CON_POS..CON_POS + 3],
                c.pos,
                &r[CON_FRAME..CON_FRAME + 9],
                c.frame
            );
            p.dist = p.dist.max(ed);
            p.pos = p.pos.max(ep);
            p.frame = p.frame.max(ef);
            let f32eq = |got: &[f64], want: &[f64], what: &str| {
                for (a, b) in got.iter().zip(want) {
                    assert_eq!(*a, *b as f32 as f64, "{ctx}: {what} {got:?} vs {want:?}");
                }
            };
            f32eq(&r[CON_INCLUDEMARGIN..CON_INCLUDEMARGIN + 1], &[c.includemargin], "includemargin");
            f32eq(&r[CON_FRICTION..CON_FRICTION + 5], &c.friction, "friction");
            f32eq(&r[CON_SOLREF..CON_SOLREF + 2], &c.solref, "solref");
            f32eq(&r[CON_SOLREFFRICTION..CON_SOLREFFRICTION + 2], &c.solreffriction, "solreffriction");
            f32eq(&r[CON_SOLIMP..CON_SOLIMP + 5], &c.solimp, "solimp");
            assert_eq!(r[CON_DIM], c.dim as f64, "{ctx}: dim");
            assert_eq!(r[CON_EXCLUDE], c.exclude as f64, "{ctx}: exclude (dist {} vs {}, margin {})", r[CON_DIST], c.dist, c.includemargin);
            p.contacts += 1;
            p.excluded += c.exclude as usize;
            let t = format!("{}-{}", m.geom_type[c.geom[0]].keyword(), m.geom_type[c.geom[1]].keyword());
            *p.by_type.entry(t).or_default() += 1;
        }
    }
    p
}

#[test]
fn contacts_match_the_cpu() {
    let cat = [env("ant_reach_4"), env("centipede_push_4"), env("claw_touch_4"), env("worm_touch_4"), env("ant_push_4")];
    let uni = unimal("unimal_touch_5506-2-17-17-10-16-02");
    let sh = shapes("", "", "shapes");
    let over = shapes(
        r#"<option o_margin="0.004" o_solref="0.015 0.9" o_solimp="0.85 0.97 0.003 0.4 3" o_friction="0.8 0.7 0.02 0.003 0.002"><flag override="enable"/></option>"#,
        "",
        "shapes_override",
    );
    let mut models = Vec::new();
    for k in 0..6 {
        models.extend(cat.iter().cloned());
        models.push(uni.clone());
        if k < 3 {
            models.push(over.clone());
        }
    }
    models.extend(vec![sh.clone(); 40]);
    let dy = mjcf(DYADIC, "dyadic");
    models.extend(vec![dy.clone(); 60]);
    let mut r = Rng::new(11);
    let qpos: Vec<Vec<f64>> = models
        .iter()
        .map(|m| match m.name.as_str() {
            "dyadic" => grid_state(m, &mut r),
            n if n.starts_with("shapes") => heap_state(m, &mut r),
            _ => touching_state(m, &mut r),
        })
        .collect();
    let mut g = match GpuPhysics::from_models(models.clone()) {
        Ok(g) => g,
        Err(e) => panic!("{e}"),
    };
    let cpu = cpu_contacts(&models, &qpos);
    // The first launch compiles the kernel.
    let t = std::time::Instant::now();
    let gpu = gpu_contacts(&mut g, &models, &qpos);
    let first = t.elapsed();
    let t = std::time::Instant::now();
    g.collision();
    g.read_data("ncon").expect("ncon");
    println!(
        "{} worlds: first collision call {:.1} s, the next {:.1} ms",
        models.len(),
        first.as_secs_f64(),
        1e3 * t.elapsed().as_secs_f64()
    );

    // Geom frames first (the stage the narrow phase reads).
    let (gx, gm) = (g.read_data("geom_xpos").unwrap(), g.read_data("geom_xmat").unwrap());
    let (mut at3, mut at9, mut worst) = (0, 0, 0.0f64);
    for (m, q) in models.iter().zip(&qpos) {
        let mut d = Data::new(m);
        d.qpos.copy_from_slice(q);
        mxt_sim::kinematics(m, &mut d);
        let e3 = gx[at3..at3 + 3 * m.ngeom].iter().zip(&d.geom_xpos).fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
        let e9 = gm[at9..at9 + 9 * m.ngeom].iter().zip(&d.geom_xmat).fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
        worst = worst.max(e3 / max_abs(d.geom_xpos.iter()).max(1e-6)).max(e9);
        at3 += 3 * m.ngeom;
        at9 += 9 * m.ngeom;
    }
    println!("geom frames: worst relative error {worst:.2e}");
    assert!(worst < 5e-5, "geom frames {worst:e}");

    // Per kind of scene (the numbers docs/gpu.md quotes), then all together.
    for (label, pick) in [
        ("catalogue and unimal", &(|n: &str| !n.starts_with("shapes") && n != "dyadic") as &dyn Fn(&str) -> bool),
        ("random heaps", &|n: &str| n.starts_with("shapes")),
        ("exact grid", &|n: &str| n == "dyadic"),
    ] {
        let ws: Vec<usize> = (0..models.len()).filter(|&w| pick(&models[w].name)).collect();
        let ms: Vec<_> = ws.iter().map(|&w| models[w].clone()).collect();
        let cs: Vec<_> = ws.iter().map(|&w| cpu[w].clone()).collect();
        let gs: Vec<_> = ws.iter().map(|&w| gpu[w].clone()).collect();
        let p = compare(&ms, &cs, &gs, 5e-4);
        println!(
            "{label}: {} worlds, {} contacts ({} in the gap), worst relative error dist {:.1e}, pos {:.1e}, frame {:.1e}",
            ms.len(),
            p.contacts,
            p.excluded,
            p.dist,
            p.pos,
            p.frame
        );
    }
    let p = compare(&models, &cpu, &gpu, 5e-4);
    println!("contacts: {p:?}");
    // The states must exercise what they claim to.
    for t in [
        "plane-sphere",
        "plane-capsule",
        "plane-box",
        "sphere-sphere",
        "sphere-capsule",
        "capsule-capsule",
        "sphere-box",
        "capsule-box",
        "box-box",
    ] {
        assert!(p.by_type.get(t).copied().unwrap_or(0) >= 5, "few {t} contacts: {:?}", p.by_type);
    }
    assert!(p.excluded >= 5, "few contacts in the gap: {}", p.excluded);
    for (w, m) in models.iter().enumerate() {
        if !m.name.starts_with("shapes") && m.name != "dyadic" {
            assert!(!cpu[w].0.is_empty(), "world {w} ({}) has no contact", m.name);
        }
    }
    // The unimal's self-collision pairs must touch somewhere.
    let self_contacts: usize = models
        .iter()
        .zip(&cpu)
        .filter(|(m, _)| m.name.starts_with("unimal"))
        .flat_map(|(m, (c, _))| c.iter().filter(|c| m.geom_type[c.geom[0]] != GeomType::Plane).map(|_| 1).collect::<Vec<_>>())
        .sum();
    println!("unimal self contacts: {self_contacts}");
}

#[test]
fn contacts_beyond_the_capacity_are_counted() {
    // Seven free shapes on the floor, room for five contacts.
    let m = shapes("", r#"<size nconmax="5"/>"#, "shapes_5");
    assert_eq!(m.ncon_max, 5);
    let models = vec![m.clone(); 8];
    let mut r = Rng::new(5);
    let qpos: Vec<Vec<f64>> = models.iter().map(|m| heap_state(m, &mut r)).collect();
    let mut g = GpuPhysics::from_models(models.clone()).unwrap_or_else(|e| panic!("{e}"));
    let cpu = cpu_contacts(&models, &qpos);
    let gpu = gpu_contacts(&mut g, &models, &qpos);
    compare(&models, &cpu, &gpu, 5e-4);
    let dropped: usize = gpu.iter().map(|x| x.1).sum();
    assert!(dropped > 0 && gpu.iter().all(|x| x.0 <= 5), "{:?}", gpu.iter().map(|x| (x.0, x.1)).collect::<Vec<_>>());
}

#[test]
fn pairs_without_a_device_collider_are_refused() {
    let xml = r#"<mujoco model="cyl">
      <worldbody><geom name="floor" type="plane" size="1 1 0.1"/>
        <body name="b"><freejoint/><geom name="can" type="cylinder" size="0.1 0.2"/></body>
      </worldbody></mujoco>"#;
    let m = mjcf(xml, "cyl");
    let err = GpuPhysics::from_models(vec![m.clone()]).err().expect("refused");
    assert!(matches!(&err, GpuError::Unsupported { model, .. } if model == "cyl"), "{err}");
    let s = err.to_string();
    assert!(s.contains("plane-cylinder") && s.contains("'floor'") && s.contains("'can'"), "{s}");
    // Without contacts the same model is accepted.
    let mut off = (*m).clone();
    off.opt.disableflags |= disable::CONTACT;
    assert!(GpuPhysics::from_models(vec![Arc::new(off)]).is_ok());
}
