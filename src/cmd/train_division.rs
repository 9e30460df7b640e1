//! `mxt train-expert --division NAME --out DIR [--jobs K] [--time-limit S]`:
//! the expert of every environment of a division, each trained by its own
//! `mxt train-expert ENV --out DIR/ENV` process with the same flags, `K`
//! at a time. Separate processes keep the runs independent (a failing or
//! diverging environment stops only its own run, each run's files are
//! those of a single `train-expert`) and share one GPU under `--sim gpu`,
//! whose driver interleaves their kernels.
//!
//! A run with a checkpoint is resumed (so the call itself resumes after an
//! interruption); one that already reached `--steps` only re-reports its
//! summary. With `--time-limit` every process gets the time left of the
//! whole call and stops at its next checkpoint past it; runs not started
//! by then are reported as waiting. `DIR/division.json` lists every
//! environment's state, rewritten (atomically) as runs finish.

use std::ffi::OsString;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::catalogue::Catalogue;
use mxt_policy::ppo::{RunFiles, RunSummary};
use serde::Serialize;

use super::train_expert::Args;

/// The paper's proficiency bar: normalized final distance below this.
pub const PROFICIENT: f64 = 0.1;

/// Flags of the division call that each child gets in its own form.
const OWN_FLAGS: [(&str, bool); 6] =
    [("--division", true), ("--jobs", true), ("--out", true), ("--time-limit", true), ("--resume", false), ("--quiet", false)];

/// One environment's line of `division.json`.
#[derive(Clone, Debug, Serialize)]
struct Entry {
    env: String,
    /// `waiting` (not started), `done` (reached --steps), `stopped` (at the
    /// time limit, resumable) or `failed` (see `error` and `DIR/ENV/train.log`).
    status: &'static str,
    env_steps: u64,
    final_distance: Option<f64>,
    success_rate: Option<f64>,
    proficient: Option<bool>,
    /// Wall seconds of this call's process for the environment.
    wall_s: f64,
    /// Environment steps per second of its rollouts.
    env_steps_per_s: f64,
    error: Option<String>,
}

impl Entry {
    fn waiting(env: &str) -> Entry {
        Entry {
            env: env.to_string(),
            status: "waiting",
            env_steps: 0,
            final_distance: None,
            success_rate: None,
            proficient: None,
            wall_s: 0.0,
            env_steps_per_s: 0.0,
            error: None,
        }
    }
}

/// The command line of this call after `train-expert`, without the flags
/// that each child sets itself.
fn forwarded(argv: &[OsString]) -> anyhow::Result<Vec<OsString>> {
    let at = argv.iter().position(|a| a == "train-expert").context("the command line has no train-expert")?;
    let mut out = Vec::new();
    let mut it = argv[at + 1..].iter();
    while let Some(a) = it.next() {
        let text = a.to_string_lossy();
        let own = OWN_FLAGS.iter().find(|(f, _)| text == *f || text.starts_with(&format!("{f}=")));
        match own {
            Some((f, true)) if text == *f => {
                it.next();
            }
            Some(_) => {}
            None => out.push(a.clone()),
        }
    }
    Ok(out)
}

fn write_table(path: &Path, division: &str, entries: &[Entry]) -> anyhow::Result<()> {
    let body = serde_json::json!({ "division": division, "proficient_below": PROFICIENT, "environments": entries });
    write_atomic(path, &serde_json::to_vec_pretty(&body)?)?;
    Ok(())
}

struct Running {
    index: usize,
    child: Child,
    started: Instant,
}

pub fn run(division: &str, args: &Args) -> anyhow::Result<()> {
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let catalogue = Catalogue::load()?;
    let envs: Vec<String> = catalogue.division(division)?.into_iter().map(String::from).collect();
    let exe = std::env::current_exe().context("locating the mxt program")?;
    let argv: Vec<OsString> = std::env::args_os().collect();
    let rest = forwarded(&argv)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let table = args.out.join("division.json");
    let deadline = args.time_limit.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let mut entries: Vec<Entry> = envs.iter().map(|e| Entry::waiting(e)).collect();
    println!("training the experts of {division}: {} environments, {} at a time, in {}", envs.len(), args.jobs, args.out.display());

    let mut next = 0;
    let mut running: Vec<Running> = Vec::new();
    loop {
        let time_left = deadline.map(|d| d.saturating_duration_since(Instant::now()));
        let out_of_time = time_left.is_some_and(|t| t.is_zero());
        while running.len() < args.jobs && next < envs.len() && !out_of_time {
            let env = &envs[next];
            let dir = args.out.join(env);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let log = std::fs::File::create(dir.join("train.log")).with_context(|| format!("creating {}/train.log", dir.display()))?;
            let mut c = Command::new(&exe);
            c.arg("train-expert").arg(env).args(&rest).arg("--out").arg(&dir).arg("--quiet");
            if RunFiles::in_dir(&dir).checkpoint.exists() {
                c.arg("--resume");
            }
            if let Some(t) = time_left {
                c.arg("--time-limit").arg(format!("{:.3}", t.as_secs_f64()));
            }
            let child = c
                .stdout(log.try_clone()?)
                .stderr(log)
                .stdin(Stdio::null())
                .spawn()
                .with_context(|| format!("starting the training of {env}"))?;
            running.push(Running { index: next, child, started: Instant::now() });
            next += 1;
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            let Some(status) = running[k].child.try_wait()? else {
                k += 1;
                continue;
            };
            let r = running.swap_remove(k);
            let env = &envs[r.index];
            let dir = args.out.join(env);
            let e = &mut entries[r.index];
            e.wall_s = r.started.elapsed().as_secs_f64();
            let summary: Option<RunSummary> =
                std::fs::read(RunFiles::in_dir(&dir).summary).ok().and_then(|b| serde_json::from_slice(&b).ok());
            match (status.success(), summary) {
                (true, Some(s)) => {
                    e.status = if s.stopped_early { "stopped" } else { "done" };
                    e.env_steps = s.env_steps;
                    e.env_steps_per_s = s.rollout_steps_per_s;
                    e.final_distance = s.eval.map(|v| v.mean_final_distance);
                    e.success_rate = s.eval.map(|v| v.success_rate);
                    e.proficient = e.final_distance.map(|d| d < PROFICIENT);
                }
                (ok, _) => {
                    e.status = "failed";
                    let log = std::fs::read_to_string(dir.join("train.log")).unwrap_or_default();
                    let last = log.lines().rev().find(|l| l.starts_with("error")).unwrap_or(if ok { "no summary.json" } else { "" });
                    e.error = Some(format!("{status}; {last}"));
                }
            }
            println!(
                "  {env}: {} after {} env steps{}, {:.0} s",
                e.status,
                e.env_steps,
                e.final_distance.map(|d| format!(", final distance {d:.4}")).unwrap_or_default(),
                e.wall_s
            );
            write_table(&table, division, &entries)?;
        }
    }
    write_table(&table, division, &entries)?;
    let count = |s: &str| entries.iter().filter(|e| e.status == s).count();
    let proficient = entries.iter().filter(|e| e.proficient == Some(true)).count();
    println!(
        "{division}: {} done ({proficient} proficient), {} stopped at the time limit, {} waiting, {} failed; wrote {}",
        count("done"),
        count("stopped"),
        count("waiting"),
        count("failed"),
        table.display()
    );
    if count("failed") > 0 {
        bail!("{} of {} trainings failed (division.json and each ENV/train.log say why)", count("failed"), envs.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forwarded_flags_drop_the_divisions_own() {
        let argv: Vec<OsString> = [
            "mxt",
            "train-expert",
            "--division",
            "d",
            "--steps",
            "40",
            "--jobs=2",
            "--out",
            "o",
            "--sim",
            "gpu",
            "--quiet",
            "--time-limit",
            "9",
        ]
        .iter()
        .map(OsString::from)
        .collect();
        let got: Vec<String> = forwarded(&argv).unwrap().iter().map(|a| a.to_string_lossy().into_owned()).collect();
        assert_eq!(got, ["--steps", "40", "--sim", "gpu"]);
    }
}
