//! A large model: `n` free boxes on a plane (default 3000), built, sized
//! and stepped a few times; prints the capacities, the bytes of one `Data`
//! and the overflow counters, and times each step and (separately) its
//! collision pass. `cargo run --release -p mxt-sim --example
//! boxes -- 3000 5 cg` (count, steps, solver: newton, cg or pgs).

use mxt_compiler::scene::{Body, Geom, GeomType, Joint, JointType, Scene, Solver};
use mxt_sim::{Data, Model};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3000);
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let solver = match args.get(3).map(String::as_str) {
        Some("newton") => Solver::Newton,
        Some("pgs") => Solver::PGS,
        _ => Solver::CG,
    };
    let mut s = Scene::new(format!("boxes_{n}"));
    s.option.solver = solver;
    s.bodies[0].geoms.push(Geom::new(GeomType::Plane, [50.0, 50.0, 0.1]));
    let side = (n as f64).sqrt().ceil() as usize;
    for i in 0..n {
        let mut b = Body::new(format!("b{i}"), 0);
        b.pos = [(i % side) as f64 * 0.3, (i / side) as f64 * 0.3, 0.11];
        b.joints.push(Joint::new(format!("j{i}"), JointType::Free));
        b.geoms.push(Geom::new(GeomType::Box, [0.1, 0.1, 0.1]));
        s.push_body(b);
    }
    let t = std::time::Instant::now();
    let m = match Model::from_scene(&s) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("refused: {e}");
            std::process::exit(1);
        }
    };
    let built = t.elapsed();
    let t = std::time::Instant::now();
    let exact_rows = mxt_sim::constraint::max_rows(&m);
    let rows_time = t.elapsed();
    println!(
        "{n} boxes: nv {}, {} candidate pairs ({:?} mode), ncon_max {} (exact {}), nefc_max {} (exact {exact_rows}), \
         built in {built:.2?} (constraint::max_rows alone {rows_time:.2?})",
        m.nv,
        m.collision.ncandidates(),
        m.collision.mode(),
        m.ncon_max,
        m.collision.max_contacts(),
        m.nefc_max,
    );
    for (name, bytes) in mxt_sim::data::buffer_bytes(&m) {
        println!("  {name}: {:.1} MB", bytes as f64 / 1e6);
    }
    println!("one Data: {:.1} MB (limit {:.1} MB)", m.memory_per_world() as f64 / 1e6, m.memory_limit as f64 / 1e6);
    let mut d = match Data::try_new(&m) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("refused: {e}");
            std::process::exit(1);
        }
    };
    for k in 0..steps {
        let t = std::time::Instant::now();
        mxt_sim::step(&m, &mut d);
        let step_time = t.elapsed();
        let line = format!(
            "step {k}: {step_time:.2?}, {} contacts, {} rows, contactfull {:?}, cnstrfull {:?}",
            d.contact.len(),
            d.efc.nefc,
            d.warning_contactfull,
            d.warning_cnstrfull
        );
        // The collision pass alone, again on the poses this step collided
        // (it refills d.contact with the same contacts).
        let t = std::time::Instant::now();
        mxt_sim::constraint::fwd_collision(&m, &mut d);
        println!("{line}; collision pass {:.2?}", t.elapsed());
    }
}
