//! `mxt pipeline` and `mxt collect` end to end on a micro preset: every
//! stage runs, the report has every section, a stopped run resumes without
//! recomputing finished work, and datasets are deterministic and skipped
//! when present.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

const ENVS: [&str; 2] = ["ant_reach_2", "worm_touch_3"];

/// Two environments, two PPO updates of 320 steps, 60 transitions, 20 BC steps of small models.
const MICRO: &str = r#"
name = "micro"
description = "test preset"
envs = ["ant_reach_2", "worm_touch_3"]
seed = 3
episode_length = 20

[expert]
steps = 640
num_envs = 4
eval_episodes = 2

[collect]
transitions = 60
obs = ["mtg_v1_base_m"]

[bc]
models = ["transformer-v2", "mlp"]
seeds = [0]
steps = 20
batch = 16
held_out_per_env = 20

[bc.sizes.transformer-v2]
d_model = 16
ffn = 32
layers = 1
heads = 2

[bc.sizes.mlp]
hidden = 32

[eval]
episodes = 2
"#;

fn mxt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mxt")).args(args).output().expect("run mxt")
}

fn ok(args: &[&str]) -> String {
    let out = mxt(args);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "mxt {args:?} failed:\n{text}");
    text
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mxt-pipeline-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn mtime(p: &Path) -> SystemTime {
    std::fs::metadata(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).modified().unwrap()
}

fn is_png(p: &Path) -> bool {
    std::fs::read(p).map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n")).unwrap_or(false)
}

#[test]
fn micro_pipeline_runs_to_a_report_resumes_and_collect_is_deterministic() {
    let root = tmp("micro");
    let preset = root.join("micro.toml");
    std::fs::write(&preset, MICRO).unwrap();
    let run = root.join("run");
    let (p, r) = (preset.to_str().unwrap(), run.to_str().unwrap());

    // A stage budget: stop after the experts.
    let text = ok(&["pipeline", "--preset", p, "--out", r, "--stop-after", "experts", "--quiet"]);
    assert!(text.contains("stopped after stage experts"), "{text}");
    assert!(!run.join("report.md").exists() && !run.join("data").exists());
    let mut kept = vec![run.join("stages/compile.json")];
    for env in ENVS {
        assert!(run.join(format!("compiled/{env}.xml")).is_file());
        kept.push(run.join(format!("experts/{env}/expert.mxtppo")));
        kept.push(run.join(format!("stages/expert-{env}.json")));
        assert!(is_png(&run.join(format!("experts/{env}/learning.png"))));
    }
    let before: Vec<SystemTime> = kept.iter().map(|p| mtime(p)).collect();

    // `mxt eval` runs a PPO expert on its environment and refuses it on another body.
    let expert = run.join("experts/ant_reach_2/expert.mxtppo");
    let e = expert.to_str().unwrap();
    let text = ok(&["eval", "--envs", "ant_reach_2", "--policy", e, "--episodes", "2", "--episode-length", "10"]);
    assert!(text.contains("ant_reach_2") && text.contains("normalized final distance"), "{text}");
    // Its inference-only policy file evaluates the same; --episodes-csv writes a row per episode.
    let policy = run.join("experts/ant_reach_2/policy.mxtexp");
    let csv = root.join("episodes.csv");
    let args = ["eval", "--envs", "ant_reach_2", "--policy", policy.to_str().unwrap(), "--episodes", "2", "--episode-length", "10"];
    let small = ok(&[&args[..], &["--episodes-csv", csv.to_str().unwrap()]].concat());
    assert_eq!(small.replace(policy.to_str().unwrap(), e), text);
    let rows: Vec<String> = std::fs::read_to_string(&csv).unwrap().lines().map(String::from).collect();
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert!(rows[0].starts_with("env,episode,seed,length,success,normalized_distance") && rows[0].contains("goal_x_0"), "{}", rows[0]);
    assert!(rows[1].starts_with("ant_reach_2,0,") && rows[2].starts_with("ant_reach_2,1,"), "{rows:?}");
    let wrong = mxt(&["eval", "--envs", "worm_touch_3", "--policy", e, "--episodes", "1", "--episode-length", "5"]);
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert!(!wrong.status.success() && err.contains("worm_touch_3") && err.contains("expert was trained on"), "{err}");

    // Without --resume an existing run directory is refused.
    let refused = mxt(&["pipeline", "--preset", p, "--out", r, "--quiet"]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));

    // The rest of the run: the experts are not trained again.
    let text = ok(&["pipeline", "--preset", p, "--out", r, "--resume", "--quiet"]);
    assert!(text.contains("report:"), "{text}");
    for line in ["transformer-v2", "mlp", "expert (PPO, per environment)", "random", "zero"] {
        assert!(text.contains(line), "summary table lacks {line}:\n{text}");
    }
    let after: Vec<SystemTime> = kept.iter().map(|p| mtime(p)).collect();
    assert_eq!(before, after, "finished expert artifacts were rewritten");

    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    for section in ["## Experts (PPO)", "## Datasets", "## Distillation (behaviour cloning)", "## Evaluation", "Per environment"] {
        assert!(report.contains(section), "report lacks {section}:\n{report}");
    }
    for env in ENVS {
        assert!(report.matches(env).count() >= 4, "report mentions {env} too rarely:\n{report}");
        assert!(is_png(&run.join(format!("plots/expert_{env}.png"))));
        for config in ["mtg_v2_base_m", "mtg_v1_base_m"] {
            assert!(run.join(format!("data/{config}/{env}.mcap")).is_file(), "dataset {config}/{env}");
        }
    }
    for m in ["transformer-v2-s0", "mlp-s0"] {
        assert!(is_png(&run.join(format!("plots/bc_{m}.png"))), "{m}");
        assert!(run.join(format!("eval/{m}.json")).is_file());
        assert!(report.contains(m));
    }
    assert!(is_png(&run.join("plots/division.png")));
    // Every evaluated number is a real number of this run.
    let ev: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("eval/random.json")).unwrap()).unwrap();
    let envs = ev["envs"].as_array().unwrap();
    assert_eq!(envs.len(), 2);
    assert!(envs.iter().all(|e| e["normalized_distance"].as_f64().is_some_and(f64::is_finite)));

    // A second resume recomputes nothing but the report.
    let done: Vec<PathBuf> = ["eval/expert.json", "eval/mlp-s0.json", "stages/collect.json", "bc/mlp-s0/checkpoint.mxtckpt"]
        .iter()
        .map(|f| run.join(f))
        .chain(ENVS.iter().map(|e| run.join(format!("data/mtg_v2_base_m/{e}.mcap"))))
        .collect();
    let t0: Vec<SystemTime> = done.iter().map(|p| mtime(p)).collect();
    ok(&["pipeline", "--preset", p, "--out", r, "--resume", "--quiet"]);
    assert_eq!(t0, done.iter().map(|p| mtime(p)).collect::<Vec<_>>());

    // `mxt collect` with the pipeline's experts and settings gives the same bytes,
    // and skips a finished file on a rerun.
    let data = root.join("data");
    let d = data.to_str().unwrap();
    let experts = run.join("experts");
    let args = [
        "collect",
        "--envs",
        ENVS[0],
        "--experts",
        experts.to_str().unwrap(),
        "--transitions",
        "60",
        "--out",
        d,
        "--obs",
        "mtg_v2_base_m",
        "--seed",
        "3",
        "--episode-length",
        "20",
        "--quiet",
    ];
    let text = ok(&args);
    assert!(text.contains("recorded 1 environments (0 already there)"), "{text}");
    let mine = data.join(format!("mtg_v2_base_m/{}.mcap", ENVS[0]));
    let theirs = run.join(format!("data/mtg_v2_base_m/{}.mcap", ENVS[0]));
    assert_eq!(std::fs::read(&mine).unwrap(), std::fs::read(&theirs).unwrap(), "same seed and expert, different dataset");
    let t = mtime(&mine);
    let text = ok(&args);
    assert!(text.contains("(exists)") && text.contains("recorded 0 environments (1 already there)"), "{text}");
    assert_eq!(mtime(&mine), t);
    let leftovers: Vec<_> = std::fs::read_dir(data.join("mtg_v2_base_m")).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");

    // A missing expert is an error that names it.
    let out = mxt(&["collect", "--envs", "claw_reach_2", "--experts", experts.to_str().unwrap(), "--out", d, "--quiet"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no expert for 'claw_reach_2'"));
    std::fs::remove_dir_all(root).unwrap();
}

/// The experts kept in the repository (docs/experts/ENV/policy.mxtexp, no
/// training checkpoint) regenerate their datasets from a clean clone, the
/// same bytes twice.
#[test]
fn kept_expert_policy_files_collect_datasets() {
    let root = tmp("kept");
    let experts = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/experts");
    assert!(experts.join("ant_touch_4/policy.mxtexp").is_file() && !experts.join("ant_touch_4/expert.mxtppo").exists());
    let collect = |out: &Path| {
        let args = ["collect", "--envs", "ant_touch_4", "--experts", experts.to_str().unwrap(), "--transitions", "40"];
        ok(&[&args[..], &["--out", out.to_str().unwrap(), "--obs", "mtg_v2_base_m", "--episode-length", "15", "--quiet"]].concat())
    };
    let (a, b) = (root.join("a"), root.join("b"));
    let text = collect(&a);
    assert!(text.contains("ant_touch_4") && text.contains("40"), "{text}");
    collect(&b);
    let file = |d: &Path| std::fs::read(d.join("mtg_v2_base_m/ant_touch_4.mcap")).unwrap();
    assert!(!file(&a).is_empty() && file(&a) == file(&b), "datasets from the kept policy file differ between runs");
    std::fs::remove_dir_all(root).unwrap();
}

/// `expert.kept`: the pipeline takes kept experts (docs/experts/, policy
/// files only, one without a summary) as they are, trains nothing, reports
/// them as kept; a missing or mismatched kept expert is an error naming it.
#[test]
fn pipeline_uses_kept_experts_without_training() {
    let root = tmp("kept-pipeline");
    let experts = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/experts");
    assert!(!experts.join("claw_reach_4/summary.json").exists(), "claw_reach_4 is the kept expert without a summary");
    let preset = |envs: &str, kept: &Path| {
        MICRO
            .replace(r#"envs = ["ant_reach_2", "worm_touch_3"]"#, envs)
            .replace("steps = 640\nnum_envs = 4\n", &format!("kept = {:?}\n", kept.to_str().unwrap()))
            .replace("transitions = 60", "transitions = 30")
    };
    let file = root.join("kept.toml");
    std::fs::write(&file, preset(r#"envs = ["ant_reach_4", "claw_reach_4"]"#, &experts)).unwrap();
    let run = root.join("run");
    let (f, r) = (file.to_str().unwrap(), run.to_str().unwrap());
    let text = ok(&["pipeline", "--preset", f, "--out", r, "--quiet"]);
    assert!(text.contains("finished"), "{text}");
    for env in ["ant_reach_4", "claw_reach_4"] {
        let ours = run.join(format!("experts/{env}/policy.mxtexp"));
        let kept = experts.join(format!("{env}/policy.mxtexp"));
        assert_eq!(std::fs::read(&ours).unwrap(), std::fs::read(&kept).unwrap(), "{env}: the kept policy file was not taken as it is");
        assert!(!run.join(format!("experts/{env}/expert.mxtppo")).exists(), "{env}: an expert was trained");
        let marker = std::fs::read_to_string(run.join(format!("stages/expert-{env}.json"))).unwrap();
        assert!(marker.contains("\"kept\"") && marker.contains("env_steps"), "{marker}");
        assert!(is_png(&run.join(format!("plots/expert_{env}.png"))));
    }
    // The learning curve gives the steps of the kept expert that has no summary.
    let claw = std::fs::read_to_string(run.join("stages/expert-claw_reach_4.json")).unwrap();
    assert!(claw.contains("\"env_steps\": 11468800"), "{claw}");
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(report.contains("Kept experts from") && report.contains("(kept: its training run)"), "{report}");
    // A resumed run reads the markers back (the kept expert without a summary has no wall time: null in JSON).
    assert!(claw.contains("\"wall_s\": null"), "{claw}");
    let again = ok(&["pipeline", "--preset", f, "--out", r, "--resume", "--quiet"]);
    assert!(again.contains("finished"), "{again}");

    // No kept expert for an environment: the error names it and the path.
    let bad = root.join("bad.toml");
    std::fs::write(&bad, preset(r#"envs = ["ant_reach_2"]"#, &experts)).unwrap();
    let out = mxt(&["pipeline", "--preset", bad.to_str().unwrap(), "--out", root.join("bad").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no kept expert for 'ant_reach_2'") && err.contains("docs/experts"), "{err}");
    // Another environment's policy file under this environment's name is refused.
    let fake = root.join("fake");
    std::fs::create_dir_all(fake.join("ant_touch_4")).unwrap();
    std::fs::copy(experts.join("ant_reach_4/policy.mxtexp"), fake.join("ant_touch_4/policy.mxtexp")).unwrap();
    std::fs::write(&bad, preset(r#"envs = ["ant_touch_4"]"#, &fake)).unwrap();
    let out = mxt(&["pipeline", "--preset", bad.to_str().unwrap(), "--out", root.join("bad2").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("ant_touch_4") && err.contains("ant_reach_4"), "{err}");
    assert!(!root.join("bad2/experts/ant_touch_4/policy.mxtexp").exists(), "a refused expert was copied");
    std::fs::remove_dir_all(root).unwrap();
}

/// Zero-shot evaluation on other (larger) bodies, variants of a model preset
/// (another observation config, no position embedding), and fine-tuning from
/// an earlier run's checkpoints through `[bc.variants.NAME] init`, with the
/// experts of that run taken as kept.
#[test]
fn pipeline_evaluates_other_bodies_trains_variants_and_fine_tunes() {
    let root = tmp("zero-shot");
    let first = MICRO
        .replace(r#"envs = ["ant_reach_2", "worm_touch_3"]"#, r#"envs = ["ant_reach_2"]"#)
        .replace(r#"models = ["transformer-v2", "mlp"]"#, r#"models = ["transformer-v2", "mlp", "v2-nope", "v2-jv"]"#)
        .replace("[eval]\nepisodes = 2\n", "[eval]\nepisodes = 2\nenvs = [\"ant_reach_2\", \"centipede_reach_3\"]\n")
        + "\n[bc.variants.v2-nope]\nmodel = \"transformer-v2\"\nposition_embedding = false\n\n[bc.variants.v2-jv]\nmodel = \"transformer-v2\"\nobs = \"mtg_v2_base_jv_rp_rr_m\"\n"
        + "\n[paper]\ntable = \"tab:test\"\n\n[paper.values]\ntransformer-v2 = 0.4066\nrandom = 1.1419\n\n[paper.std]\nrandom = 0.41\n";
    let file = root.join("first.toml");
    std::fs::write(&file, &first).unwrap();
    let run1 = root.join("run1");
    let text = ok(&["pipeline", "--preset", file.to_str().unwrap(), "--out", run1.to_str().unwrap(), "--quiet"]);
    for name in ["v2-nope", "v2-jv"] {
        assert!(text.contains(name), "{text}");
    }
    // Datasets of the variant's config, models sized for the evaluation's largest body.
    assert!(run1.join("data/mtg_v2_base_jv_rp_rr_m/ant_reach_2.mcap").is_file());
    let header = |dir: &str| {
        let bytes = std::fs::read(run1.join(format!("bc/{dir}/summary.json"))).unwrap();
        serde_json::from_slice::<serde_json::Value>(&bytes).unwrap()["model"].clone()
    };
    let rows_of = |m: &serde_json::Value| m["max_rows"].as_u64().unwrap();
    let (v2, nope, jv, mlp) = (header("transformer-v2-s0"), header("v2-nope-s0"), header("v2-jv-s0"), header("mlp-s0"));
    assert!(rows_of(&v2) > 10 && rows_of(&v2) == rows_of(&mlp), "not sized for centipede_reach_3: {v2}");
    assert_eq!(nope["position_embedding"], false);
    assert_eq!(v2["position_embedding"], true);
    assert_eq!(jv["obs_config"], "mtg_v2_base_jv_rp_rr_m");
    let eval = std::fs::read_to_string(run1.join("eval/v2-nope-s0.json")).unwrap();
    assert!(eval.contains("centipede_reach_3") && eval.contains("ant_reach_2"), "{eval}");
    let expert = std::fs::read_to_string(run1.join("eval/expert.json")).unwrap();
    assert!(!expert.contains("centipede_reach_3"), "experts evaluated on a body they were not trained on: {expert}");
    let report = std::fs::read_to_string(run1.join("report.md")).unwrap();
    assert!(report.contains("evaluated on 2 environments") && report.contains("| centipede_reach_3 |"), "{report}");
    // The paper's column, beside ours.
    assert!(report.contains("tab:test") && report.contains("| paper |"), "{report}");
    assert!(report.contains("this run: 20 BC steps of batch 16, 1 seed(s), smaller than the paper's"), "{report}");
    let evaluation = &report[report.find("## Evaluation").unwrap()..];
    let row = |name: &str| evaluation.lines().find(|l| l.starts_with(&format!("| {name} |"))).unwrap_or_default().to_string();
    assert!(row("transformer-v2").contains("| 0.4066 |") && row("random").contains("| 1.1419 ± 0.41 |"), "{report}");
    assert!(row("mlp").contains("| – |"), "{report}");

    // Fine-tuning: the first run's experts kept, its transformer's checkpoint per seed as the start.
    let ck = run1.join("bc/transformer-v2-s{seed}/checkpoint.mxtckpt");
    let second = first
        .replace("steps = 640\nnum_envs = 4\n", &format!("kept = {:?}\n", run1.join("experts").to_str().unwrap()))
        .replace(r#"models = ["transformer-v2", "mlp", "v2-nope", "v2-jv"]"#, r#"models = ["v2-ft"]"#)
        .replace("[bc.sizes.mlp]\nhidden = 32\n", "")
        .replace("[bc.sizes.transformer-v2]\nd_model = 16\nffn = 32\nlayers = 1\nheads = 2\n", "");
    let second = second[..second.find("\n[bc.variants.v2-nope]").unwrap()].to_string()
        + "\n[paper]\ntable = \"tab:test\"\n\n[paper.values]\nrandom = 1.1419\n"
        + &format!("\n[bc.variants.v2-ft]\nmodel = \"transformer-v2\"\ninit = {:?}\n", ck.to_str().unwrap());
    let file2 = root.join("second.toml");
    std::fs::write(&file2, &second).unwrap();
    let run2 = root.join("run2");
    ok(&["pipeline", "--preset", file2.to_str().unwrap(), "--out", run2.to_str().unwrap(), "--quiet"]);
    let tuned = mxt_policy::checkpoint::Checkpoint::load(&run2.join("bc/v2-ft-s0/checkpoint.mxtckpt")).unwrap();
    let start = mxt_policy::checkpoint::Checkpoint::load(&run1.join("bc/transformer-v2-s0/checkpoint.mxtckpt")).unwrap();
    assert_eq!(tuned.header.model, start.header.model, "the fine-tuned model is not the checkpoint's");
    assert_ne!(tuned.params, start.params);
    // A missing start checkpoint is named before anything trains.
    let bad = second.replace("transformer-v2-s{seed}", "no-such-run-s{seed}");
    std::fs::write(&file2, bad).unwrap();
    let out = mxt(&["pipeline", "--preset", file2.to_str().unwrap(), "--out", root.join("run3").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no-such-run-s0") && err.contains("v2-ft"), "{err}");
    std::fs::remove_dir_all(root).unwrap();
}

/// The distilled policies kept in docs/results/ (inference-only files) load
/// and act from a clean clone, as the README's reproduction command needs.
#[test]
fn kept_distilled_policies_evaluate() {
    for model in ["transformer-v2", "mlp"] {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("docs/results/tiny/{model}/seed0/policy.mxtckpt"));
        let ck = mxt_policy::checkpoint::Checkpoint::load(&file).unwrap();
        assert!(ck.adam.is_none(), "{model}: the kept file carries optimizer state");
        assert_eq!(ck.header.model.name, model);
        let args = ["eval", "--envs", "ant_reach_4", "centipede_reach_3", "--episodes", "1", "--episode-length", "10"];
        let text = ok(&[&args[..], &["--policy", file.to_str().unwrap()]].concat());
        assert!(text.contains("centipede_reach_3") && text.contains("normalized final distance"), "{text}");
    }
}

#[test]
fn ppo_update_bench_prints_a_reproducible_digest() {
    let run = || {
        let out = ok(&["bench", "ppo-update", "--preset", "cpu", "--backends", "ndarray", "--warmup", "0", "--updates", "1"]);
        let line =
            out.lines().find(|l| l.trim_start().starts_with("ndarray")).unwrap_or_else(|| panic!("no ndarray line in:\n{out}")).to_string();
        assert!(out.contains("190 observations and 8 actions (ant_reach_4)") && line.contains("SGD samples/s"), "{out}");
        line.split("params digest ").nth(1).and_then(|s| s.get(..16)).unwrap_or_default().to_string()
    };
    let digest = run();
    assert_eq!(digest.len(), 16);
    assert_eq!(digest, run());
}

#[test]
fn plot_redraws_a_kept_expert_curve() {
    let dir = tmp("plot");
    let kept = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/experts/ant_reach_4/learning.csv");
    std::fs::copy(kept, dir.join("learning.csv")).unwrap();
    let out = ok(&["plot", dir.to_str().unwrap(), "--title", "ant_reach_4"]);
    assert!(out.contains("learning.png") && is_png(&dir.join("learning.png")), "{out}");
    assert!(!mxt(&["plot", dir.join("nowhere").to_str().unwrap()]).status.success());
}
