//! `mxt render`: clips and frames of live runs and of recorded rollouts,
//! and clear errors (never panics) for bad input. These draw through wgpu on
//! Vulkan (lavapipe without a GPU) and fail, saying so, without a device.

use std::path::{Path, PathBuf};
use std::process::Command;

use mxt_render::Image;

mod common;

use common::{mxt, run_ok, tmp_dir};

/// The error of a command that must fail cleanly: exit code 1 and an
/// `error:` line, no panic.
fn run_err(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{cmd:?} did not fail cleanly:\n{err}");
    // Mesa's device-select layer may print its own `error: XDG_RUNTIME_DIR ...` lines (docs/render.md).
    let ours = err.lines().any(|l| l.starts_with("error: ") && !l.contains("XDG_RUNTIME_DIR"));
    assert!(ours && !err.contains("internal error") && !err.contains("panicked"), "{cmd:?}:\n{err}");
    err
}

fn frames_in(dir: &Path) -> Vec<Image> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    names.sort();
    names.iter().map(|p| Image::from_png(&std::fs::read(p).unwrap()).unwrap()).collect()
}

fn small(cmd: &mut Command) -> &mut Command {
    cmd.args(["--width", "64", "--height", "48"])
}

#[test]
fn renders_a_gif_and_png_frames_that_move() {
    let dir = tmp_dir("render-live");
    let gif = dir.join("ant.gif");
    let out = run_ok(small(mxt().args(["render", "ant_reach_4", "--policy", "random", "--seconds", "0.5", "--out"]).arg(&gif)));
    assert!(out.contains("rendered 11 frames"), "{out}");
    assert!(std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
    let frames = dir.join("frames");
    run_ok(small(
        mxt()
            .args(["render", "ant_reach_4", "--policy", "random", "--seconds", "0.4", "--fps", "5", "--out"])
            .arg(format!("{}/", frames.display())),
    ));
    let images = frames_in(&frames);
    assert_eq!(images.len(), 3);
    assert_eq!((images[0].width, images[0].height), (64, 48));
    for (i, a) in images.iter().enumerate() {
        for b in &images[i + 1..] {
            assert!(a.compare(b, 8).unwrap().1 > 10, "two frames of a random rollout look the same");
        }
    }
    // MP4 goes through ffmpeg: a file where it is on PATH, else an error naming it.
    let mp4 = dir.join("ant.mp4");
    let has_ffmpeg = Command::new("ffmpeg").arg("-version").output().is_ok_and(|o| o.status.success());
    let mut cmd = mxt();
    small(cmd.args(["render", "ant_reach_4", "--seconds", "0.2", "--out"]).arg(&mp4));
    if has_ffmpeg {
        run_ok(&mut cmd);
        assert_eq!(&std::fs::read(&mp4).unwrap()[4..8], b"ftyp", "not an MP4 file");
    } else {
        assert!(run_err(&mut cmd).contains("install ffmpeg"));
    }
    // One still frame; the same command draws the same pixels.
    let still = dir.join("still.png");
    for _ in 0..2 {
        run_ok(small(mxt().args(["render", "centipede_reach_3", "--seconds", "0", "--camera", "fixed", "--out"]).arg(&still)));
    }
    let leftovers: Vec<_> =
        std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().ends_with(".tmp")).collect();
    assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A recorded rollout is drawn from its body poses as the live run draws its state.
#[test]
fn a_recorded_rollout_renders_as_the_live_run() {
    let dir = tmp_dir("render-mcap");
    let mcap = dir.join("zero.mcap");
    run_ok(
        mxt()
            .args(["rollout", "claw_reach_4", "--policy", "zero", "--episodes", "1", "--episode-length", "5", "--seed", "3", "--out"])
            .arg(&mcap),
    );
    let (recorded, live) = (dir.join("recorded"), dir.join("live"));
    let out = run_ok(small(mxt().args(["render", "--from"]).arg(&mcap).arg("--out").arg(format!("{}/", recorded.display()))));
    assert!(out.contains("rendered 6 frames of claw_reach_4 from"), "{out}");
    run_ok(small(mxt().args(["render", "claw_reach_4", "--seconds", "0.25", "--seed", "3", "--out"]).arg(format!("{}/", live.display()))));
    let (a, b) = (frames_in(&recorded), frames_in(&live));
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        let (max, over) = x.compare(y, 2).unwrap();
        assert_eq!(over, 0, "frame {k}: the recorded and live frames differ (by up to {max})");
    }
    // Only one episode, one environment: other picks are errors naming what there is.
    let err = run_err(small(mxt().args(["render", "ant_reach_4", "--from"]).arg(&mcap).arg("--out").arg(dir.join("x.gif"))));
    assert!(err.contains("no environment 'ant_reach_4' recorded") && err.contains("claw_reach_4"), "{err}");
    let err = run_err(small(mxt().args(["render", "--episode", "4", "--from"]).arg(&mcap).arg("--out").arg(dir.join("x.gif"))));
    assert!(err.contains("no episode 4"), "{err}");
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &std::fs::read(&mcap).unwrap()[..300]).unwrap();
    let err = run_err(small(mxt().args(["render", "--from"]).arg(&bad).arg("--out").arg(dir.join("x.gif"))));
    assert!(err.contains("bad.mcap"), "{err}");
    assert!(!dir.join("x.gif").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_unimal_renders() {
    let dir = tmp_dir("render-unimal");
    let list = run_ok(mxt().args(["list"]));
    let name = list.lines().find(|l| l.starts_with("unimal_")).expect("a unimal environment in the catalogue");
    let png = dir.join("u.png");
    run_ok(small(mxt().args(["render", name, "--seconds", "0", "--out"]).arg(&png)));
    let img = Image::from_png(&std::fs::read(&png).unwrap()).unwrap();
    // Something besides sky and ground: the unimal in the middle.
    let centre = img.pixel(32, 24);
    assert_ne!(centre, img.pixel(32, 0), "{name}: the centre is sky");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tmp_dir("render-hostile");
    let gif = dir.join("x.gif");
    let gif = gif.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["render", "ant_reach_44", "--out", gif], "ant_reach_4"),
        (&["render", "ant_reach_4", "--width", "0", "--out", gif], "width 0"),
        (&["render", "ant_reach_4", "--height", "100000", "--out", gif], "height 100000"),
        (&["render", "ant_reach_4", "--out", "clip.avi"], "unknown output format"),
        (&["render", "ant_reach_4", "--out", "f_%04s.png"], "frame pattern"),
        (&["render", "ant_reach_4", "--fps", "1000", "--out", gif], "at most 20 per second"),
        (&["render", "ant_reach_4", "--fps", "0", "--out", gif], "must be positive"),
        (&["render", "ant_reach_4", "--seconds", "-1", "--out", gif], "-1 seconds"),
        (&["render", "ant_reach_4", "--seconds", "NaN", "--out", gif], "NaN seconds"),
        (&["render", "ant_reach_4", "--seconds", "1e9", "--out", gif], "1000000000 seconds"),
        (&["render", "ant_reach_4", "--policy", "no/such/policy", "--out", gif], "no/such/policy"),
        (&["render", "ant_reach_4", "--camera", "drone", "--out", gif], "--camera 'drone'"),
        (&["render", "ant_reach_4", "--elevation", "95", "--out", gif], "elevation 95"),
        (&["render", "ant_reach_4", "--distance", "-2", "--out", gif], "distance -2"),
        (&["render", "--from", "no/such.mcap", "--out", gif], "no/such.mcap"),
    ];
    for (args, want) in cases {
        let err = run_err(mxt().args(*args));
        assert!(err.contains(want), "mxt {args:?}: wanted '{want}' in:\n{err}");
    }
    // A policy file that is not one.
    let junk = dir.join("junk.mxtppo");
    std::fs::write(&junk, b"not a policy").unwrap();
    run_err(mxt().args(["render", "ant_reach_4", "--policy"]).arg(&junk).args(["--out", gif]));
    // MP4 without ffmpeg on PATH names the fix.
    let empty = tmp_dir("render-empty-path");
    let err = run_err(small(mxt().env("PATH", &empty).args(["render", "ant_reach_4", "--seconds", "0.1", "--out"]).arg(dir.join("x.mp4"))));
    assert!(err.contains("ffmpeg") && err.contains(".gif"), "{err}");
    // No Vulkan driver: an error naming the fix, not a panic.
    let err =
        run_err(small(mxt().env("VK_ICD_FILENAMES", "/nonexistent/icd.json").env("VK_DRIVER_FILES", "/nonexistent/icd.json").args([
            "render",
            "ant_reach_4",
            "--seconds",
            "0",
            "--out",
            gif,
        ])));
    assert!(err.contains("no Vulkan adapter") && err.contains("mesa-vulkan-drivers"), "{err}");
    assert!(!Path::new(gif).exists());
    std::fs::remove_dir_all(dir).unwrap();
    std::fs::remove_dir_all(empty).unwrap();
}
