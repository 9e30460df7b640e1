//! MJCF reading and writing.
//!
//! - [`write_mjcf`]: a [`Scene`] as MJCF that MuJoCo loads as is. Every
//!   attribute is written explicitly (no MuJoCo default is relied upon) and
//!   floats use the shortest text that parses back to the same bits, so
//!   `read_mjcf_str(&write_mjcf(s), ..) == s`.
//! - [`read_mjcf_str`], [`read_mjcf_file`]: MJCF -> [`Scene`], resolving
//!   `<default>` classes, `childclass`, `compiler angle/eulerseq/autolimits`,
//!   every orientation form, `<include>` and the actuator shortcuts the way
//!   MuJoCo's parser does, and the `<sensor>`s and `<keyframe>`s mxt
//!   simulates. Elements that cannot change physics (assets, cameras,
//!   lights, visual settings) are dropped; anything that would change
//!   physics or sensing and that the IR cannot hold is an [`crate::Error::Mjcf`].
//!
//! `docs/mjcf.md` lists what is supported, dropped and rejected.

use std::path::Path;

use crate::error::{Error, Result};
use crate::scene::Scene;

mod reader;
mod writer;

/// Name of the `<custom><text>` element that carries the task as JSON.
pub const TASK_TEXT_NAME: &str = "mxt_task";

/// The scene as MJCF text (deterministic bytes).
pub fn write_mjcf(scene: &Scene) -> String {
    writer::write(scene)
}

/// Reads MJCF text. `file` names the source in error messages; `<include>`
/// files are resolved relative to its directory.
pub fn read_mjcf_str(xml: &str, file: &str) -> Result<Scene> {
    reader::read(xml, file)
}

/// Reads an MJCF file.
pub fn read_mjcf_file(path: &Path) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    read_mjcf_str(&text, &path.to_string_lossy())
}

/// Formats a float so that Rust's (and C's `strtod`) parsing gives back the
/// same value: the shortest round-trip digits, in exponent form only for very
/// small or very large magnitudes (where plain digits would be long).
pub(crate) fn fmt_f64(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    let a = x.abs();
    if (1e-5..1e16).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::fmt_f64;

    #[test]
    fn floats_print_short_and_parse_back_exactly() {
        let values = [0.1, -0.35, 1e-6, 1.0 / 3.0, 123456789.123, 6.02e23, -2.5e-300, 0.060000000000000005, 1e16, 9.999e15];
        for v in values {
            let s = fmt_f64(v);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{v} -> {s}");
        }
        assert_eq!(fmt_f64(0.5), "0.5");
        assert_eq!(fmt_f64(1e-6), "1e-6");
        assert_eq!(fmt_f64(-0.0), "0");
        assert_eq!(fmt_f64(200.0), "200");
    }
}
