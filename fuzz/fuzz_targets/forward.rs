//! A fuzzed model and a fuzzed state: the simulator builds the model or
//! refuses it with an error, and steps any state without panicking.
//!
//! Input layout: two bytes (little endian) give the length of the MJCF text
//! that follows; the remaining bytes are the state. Its first byte picks how
//! the rest becomes numbers (0: raw f64 bits, NaN and infinities included;
//! otherwise: signed bytes / 16, a moderate state), filling qpos, qvel and
//! ctrl in turn (what is left keeps the reference state).
#![no_main]

use libfuzzer_sys::fuzz_target;
use mxt_compiler::mjcf;

/// Models larger than this are skipped (time per input stays small).
const MAX_BODIES: usize = 64;
const STEPS: usize = 4;

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let len = u16::from_le_bytes([data[0], data[1]]) as usize;
    let rest = &data[2..];
    let (xml, state) = rest.split_at(len.min(rest.len()));
    let Ok(text) = std::str::from_utf8(xml) else { return };
    let Ok(scene) = mjcf::read_mjcf_str(text, "fuzz.xml") else { return };
    if scene.bodies.len() > MAX_BODIES {
        return;
    }
    let Ok(model) = mxt_sim::Model::from_scene(&scene) else { return };
    let mut d = mxt_sim::Data::new(&model);
    let values: Vec<f64> = match state.split_first() {
        None => Vec::new(),
        Some((0, raw)) => raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect(),
        Some((_, bytes)) => bytes.iter().map(|&b| f64::from(b as i8) / 16.0).collect(),
    };
    let mut it = values.into_iter();
    for x in d.qpos.iter_mut().chain(d.qvel.iter_mut()).chain(d.ctrl.iter_mut()) {
        match it.next() {
            Some(v) => *x = v,
            None => break,
        }
    }
    for _ in 0..STEPS {
        mxt_sim::step(&model, &mut d);
    }
});
