//! Bad MJCF gives an error that names the problem and where it is; never a panic.

mod common_mjcf;

use std::path::Path;

use common_mjcf::random::Rng;
use common_mjcf::unimal_fixtures;
use mxt_compiler::mjcf::{read_mjcf_file, read_mjcf_str};
use mxt_compiler::Error;

/// Every corpus file with words its error message must contain.
const EXPECTED: [(&str, &[&str]); 50] = [
    ("bad_xml.xml", &["malformed XML", ":3:"]),
    ("empty.xml", &["malformed XML"]),
    ("bad_root.xml", &["<robot>", "root element must be <mujoco>"]),
    ("unknown_element.xml", &[":3:", "<blob>", "unknown"]),
    ("unknown_attribute.xml", &[":4:", "<geom>", "'colour'", "unknown"]),
    ("unknown_value.xml", &["<geom>", "'type'", "'blob'"]),
    ("bad_number.xml", &["<geom>", "'size'", "bad number '0.1x'"]),
    ("not_finite.xml", &["<geom>", "'mass'", "finite"]),
    ("wrong_count.xml", &["<body>", "'pos'", "expected 3 numbers"]),
    ("missing_joint.xml", &[":9:", "<motor>", "'joint'", "unknown joint 'knee'"]),
    ("no_transmission.xml", &["<motor>", "missing transmission"]),
    ("tendon.xml", &["<spatial>", "spatial tendons are not supported"]),
    ("tendon_unknown_joint.xml", &[":12:", "<joint>", "'joint'", "unknown joint 'knee'"]),
    ("tendon_ball_joint.xml", &[":11:", "<joint>", "'joint'", "hinge and slide"]),
    ("tendon_no_coef.xml", &["<joint>", "'coef'", "missing required attribute"]),
    ("tendon_springlength.xml", &["<fixed>", "'springlength'", "above the second"]),
    ("tendon_actuator_unknown.xml", &["<motor>", "'tendon'", "unknown tendon 'cable'"]),
    ("tendon_polynomial.xml", &["<fixed>", "'stiffness'", "polynomial"]),
    ("equality.xml", &["<weld>", "not supported"]),
    ("equality_unknown_joint.xml", &[":10:", "<joint>", "'joint2'", "unknown joint 'knee'"]),
    ("equality_ball_joint.xml", &["<joint>", "'joint1'", "hinges and slides"]),
    ("equality_unknown_tendon.xml", &["<tendon>", "'tendon1'", "unknown tendon 'cable'"]),
    ("mesh_geom.xml", &["<geom>", "'type'", "mesh"]),
    ("unknown_class.xml", &[":7:", "<joint>", "'class'", "unknown default class 'arm'"]),
    ("joint_in_world.xml", &["<joint>", "world body cannot have joints"]),
    ("repeated_name.xml", &[":4:", "<body>", "repeated body name 'leg'"]),
    ("zero_quat.xml", &["<body>", "'quat'", "zero quaternion"]),
    ("bad_range.xml", &["<joint>", "'range'", "range[0] should be smaller"]),
    ("multiple_orientation.xml", &["<body>", "multiple orientation"]),
    ("include_missing.xml", &["<include>", "'file'", "cannot read", "no_such_file.xml"]),
    ("bad_task.xml", &["<text>", "'data'", "bad mxt task JSON"]),
    ("fromto_sphere.xml", &["<geom>", "'fromto'", "fromto requires"]),
    ("negative_size.xml", &["<geom>", "'size'", "must be positive"]),
    ("plane_in_moving_body.xml", &[":5:", "<geom>", "plane only allowed in static bodies"]),
    ("dampratio.xml", &["<position>", "'dampratio'"]),
    ("unknown_exclude_body.xml", &["<exclude>", "'body2'", "unknown body 'ghost'"]),
    ("muscle.xml", &["<muscle>", "not supported"]),
    ("bad_flag.xml", &["<flag>", "'gravity'", "'off'"]),
    ("include_cycle.xml", &["<include>", "include cycle"]),
    ("degree_typo.xml", &["<compiler>", "'angle'", "'degrees'"]),
    ("sensor_unknown_object.xml", &[":14:", "<jointpos>", "'joint'", "unknown joint 'knee'"]),
    ("sensor_unsupported.xml", &[":14:", "<rangefinder>", "not supported"]),
    ("sensor_ball_joint.xml", &["<jointvel>", "'joint'", "'ball'", "slide or hinge"]),
    ("sensor_unlimited.xml", &["<jointlimitfrc>", "'joint'", "not limited"]),
    ("sensor_cutoff_quat.xml", &["<framequat>", "'cutoff'", "quaternion"]),
    ("sensor_history.xml", &["<jointpos>", "'nsample'", "history"]),
    ("sensor_camera.xml", &["<framepos>", "'objtype'", "camera"]),
    ("sensor_reference.xml", &["<framepos>", "'reftype'", "together"]),
    ("keyframe_size.xml", &[":14:", "<key>", "'qpos'", "expected 5 numbers (nq = 5), got 4"]),
    ("keyframe_act.xml", &["<key>", "'act'", "expected 0 numbers"]),
];

fn corpus() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed")
}

#[test]
fn every_malformed_file_gives_an_error_naming_the_problem() {
    let dir = corpus();
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".xml"))
        .collect();
    files.sort();
    let mut listed: Vec<String> = EXPECTED.iter().map(|(f, _)| f.to_string()).collect();
    listed.sort();
    assert_eq!(files, listed, "the corpus and the expectation table must list the same files");
    for (file, words) in EXPECTED {
        let path = dir.join(file);
        let err = match read_mjcf_file(&path) {
            Ok(_) => panic!("{file}: read without error"),
            Err(e) => e,
        };
        assert!(matches!(err, Error::Mjcf { .. }), "{file}: not an MJCF error: {err:?}");
        let msg = err.to_string();
        assert!(msg.contains(file), "{file}: message does not name the file: {msg}");
        for w in words {
            assert!(msg.contains(w), "{file}: message lacks {w:?}: {msg}");
        }
    }
}

/// Truncations and byte flips of real models: any outcome but a panic.
#[test]
fn mangled_models_never_panic() {
    let mut rng = Rng::new(7);
    for f in unimal_fixtures().iter().take(8) {
        let text = std::fs::read_to_string(f).unwrap();
        let bytes = text.as_bytes();
        for _ in 0..60 {
            let mut b = bytes.to_vec();
            match rng.below(3) {
                0 => b.truncate(rng.below(b.len())),
                1 => {
                    for _ in 0..1 + rng.below(4) {
                        let k = rng.below(b.len());
                        b[k] = b"<>\"=/ 0.-e9xq&;"[rng.below(15)];
                    }
                }
                _ => {
                    let k = rng.below(b.len());
                    let len = rng.below(64).min(b.len() - k);
                    b.drain(k..k + len);
                }
            }
            let s = String::from_utf8_lossy(&b);
            let _ = read_mjcf_str(&s, "mangled.xml");
        }
    }
}
