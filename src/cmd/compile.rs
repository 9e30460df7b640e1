//! `mxt compile ENV... --out DIR` / `mxt compile --all --out DIR`.
//!
//! Writes `DIR/ENV.xml` (MJCF), `DIR/ENV.urdf` (the agent) and
//! `DIR/ENV.mtg.json` (the morphology-task graph) per environment, each file
//! atomically and with deterministic bytes, then one summary line.
//! Scenes come from `mxt_unimal::EnvResolver`: procedural environments are
//! composed by `compose::compile_env_in`, unimal ones by crate mxt-unimal from the unimal directory (`$MXT_UNIMAL_DIR`, else
//! `../shared/fixtures/unimals`; docs/unimal.md). `--all` means every catalogue
//! environment when that directory exists; without it the unimal environments
//! are counted as skipped in the summary, and a named one fails saying why.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::catalogue::Morphology;
use mxt_compiler::{mjcf, mtg, urdf};
use mxt_unimal::EnvResolver;

#[derive(clap::Args)]
pub struct Args {
    /// Environment names from the catalogue (`mxt list`).
    pub envs: Vec<String>,
    /// Compile every catalogue environment (unimal ones only when the unimal directory exists).
    #[arg(long)]
    pub all: bool,
    /// Output directory.
    #[arg(long, default_value = "out/compiled")]
    pub out: PathBuf,
}

/// What one invocation did.
#[derive(Debug, Default, PartialEq)]
pub struct Summary {
    /// Environments written, in order.
    pub compiled: Vec<String>,
    /// Unimal environments left out of `--all` (no unimal directory).
    pub skipped_unimal: usize,
    /// (environment, error message) of those that failed.
    pub failed: Vec<(String, String)>,
}

impl Summary {
    /// The closing line.
    pub fn line(&self, out: &Path) -> String {
        let mut s = format!("compiled {} environments ({} files) into {}", self.compiled.len(), 3 * self.compiled.len(), out.display());
        if self.skipped_unimal > 0 {
            s += &format!("; skipped {} unimal environments (no unimal directory: set MXT_UNIMAL_DIR)", self.skipped_unimal);
        }
        if !self.failed.is_empty() {
            s += &format!("; {} failed", self.failed.len());
        }
        s
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let summary = compile_envs(&EnvResolver::load()?, &args.envs, args.all, &args.out)?;
    for (name, err) in &summary.failed {
        eprintln!("error: {name}: {err}");
    }
    println!("{}", summary.line(&args.out));
    if !summary.failed.is_empty() {
        bail!("{} of {} environments failed", summary.failed.len(), summary.failed.len() + summary.compiled.len());
    }
    Ok(())
}

/// Compiles `names` (or, with `all`, every catalogue environment, the unimal
/// ones only when the resolver has a unimal directory) into `out`. Every name is
/// checked against the catalogue before anything is written; an unknown name is
/// the catalogue's error (with suggestions).
pub fn compile_envs(envs: &EnvResolver, names: &[String], all: bool, out: &Path) -> anyhow::Result<Summary> {
    let catalogue = envs.catalogue();
    let have_unimals = envs.unimal_dir().is_some();
    let mut summary = Summary::default();
    let selected: Vec<String> = match (all, names.is_empty()) {
        (true, false) => bail!("give environment names or --all, not both"),
        (false, true) => bail!("no environment given: name some (see `mxt list`) or pass --all"),
        (true, true) => {
            let mut v = Vec::new();
            for e in catalogue.entries() {
                match e.spec.morphology {
                    Morphology::Procedural(_) => v.push(e.name().to_string()),
                    Morphology::Unimal { .. } if have_unimals => v.push(e.name().to_string()),
                    Morphology::Unimal { .. } => summary.skipped_unimal += 1,
                }
            }
            v
        }
        (false, false) => {
            for n in names {
                catalogue.entry(n)?;
            }
            names.to_vec()
        }
    };
    for name in selected {
        match compile_one(envs, &name, out) {
            Ok(()) => summary.compiled.push(name),
            Err(e) => summary.failed.push((name, format!("{e:#}"))),
        }
    }
    Ok(summary)
}

/// The three files of one environment.
fn compile_one(envs: &EnvResolver, name: &str, out: &Path) -> anyhow::Result<()> {
    let scene = envs.scene(name)?;
    let xml = mjcf::write_mjcf(&scene);
    let urdf = urdf::write_urdf(&scene)?;
    let graph = mtg::build_mtg(&scene)?.to_json();
    // Build all three before writing any, so a failing env leaves no partial set.
    for (ext, bytes) in [("xml", xml.as_bytes()), ("urdf", urdf.as_bytes()), ("mtg.json", graph.as_bytes())] {
        let path = out.join(format!("{name}.{ext}"));
        write_atomic(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mxt_compiler::catalogue::Catalogue;
    use mxt_compiler::compose;

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mxt-compile-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    fn no_unimals() -> EnvResolver {
        EnvResolver::new(Catalogue::load().unwrap(), Err("no unimal directory in this test".into()))
    }

    #[test]
    fn writes_three_deterministic_files_per_env() {
        let catalogue = Catalogue::load().unwrap();
        let envs = names(&["ant_reach_3", "claw_push_2"]);
        let (a, b) = (tmp("a"), tmp("b"));
        let s = compile_envs(&no_unimals(), &envs, false, &a).unwrap();
        assert_eq!(s.compiled, envs);
        assert!(s.failed.is_empty());
        compile_envs(&no_unimals(), &envs, false, &b).unwrap();
        for env in &envs {
            for ext in ["xml", "urdf", "mtg.json"] {
                let f = format!("{env}.{ext}");
                let x = std::fs::read(a.join(&f)).unwrap();
                assert!(!x.is_empty(), "{f}");
                assert_eq!(x, std::fs::read(b.join(&f)).unwrap(), "{f} differs between runs");
            }
            let scene = compose::compile_env_in(&catalogue, env).unwrap();
            let xml = std::fs::read_to_string(a.join(format!("{env}.xml"))).unwrap();
            assert_eq!(xml, mjcf::write_mjcf(&scene));
            let json = std::fs::read_to_string(a.join(format!("{env}.mtg.json"))).unwrap();
            assert_eq!(mtg::Mtg::from_json(&json, env).unwrap(), mtg::build_mtg(&scene).unwrap());
        }
        let leftovers: Vec<_> =
            std::fs::read_dir(&a).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().ends_with(".tmp")).collect();
        assert!(leftovers.is_empty());
        assert_eq!(std::fs::read_dir(&a).unwrap().count(), 6);
        assert!(s.line(&a).starts_with("compiled 2 environments (6 files) into "));
        std::fs::remove_dir_all(a).unwrap();
        std::fs::remove_dir_all(b).unwrap();
    }

    #[test]
    fn unknown_names_fail_before_anything_is_written() {
        let out = tmp("unknown");
        let err = compile_envs(&no_unimals(), &names(&["ant_reach_3", "ant_reech_3"]), false, &out).unwrap_err().to_string();
        assert!(err.contains("unknown environment 'ant_reech_3'") && err.contains("ant_reach_3"), "{err}");
        assert!(!out.exists(), "nothing written");
    }

    #[test]
    fn a_named_unimal_env_fails_without_a_unimal_directory() {
        let catalogue = Catalogue::load().unwrap();
        let unimal =
            catalogue.entries().iter().find(|e| matches!(e.spec.morphology, Morphology::Unimal { .. })).unwrap().name().to_string();
        let out = tmp("unimal");
        let s = compile_envs(&no_unimals(), std::slice::from_ref(&unimal), false, &out).unwrap();
        assert!(s.compiled.is_empty());
        assert_eq!(s.failed.len(), 1);
        assert!(s.failed[0].1.contains(&unimal) && s.failed[0].1.contains("no unimal directory"), "{:?}", s.failed);
        assert!(s.line(&out).ends_with("; 1 failed"));
        let none = compile_envs(&no_unimals(), &[], false, &out).unwrap_err().to_string();
        assert!(none.contains("--all"), "{none}");
        let both = compile_envs(&no_unimals(), &[unimal], true, &out).unwrap_err().to_string();
        assert!(both.contains("not both"), "{both}");
        let _ = std::fs::remove_dir_all(out);
    }

    #[test]
    fn a_named_unimal_env_compiles_from_the_unimal_directory() {
        let catalogue = Catalogue::load().unwrap();
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals");
        let envs = names(&["unimal_reach_handsup_5506-3-10-01-14-19-06", "ant_reach_3"]);
        let out = tmp("unimal-ok");
        let s = compile_envs(&EnvResolver::new(catalogue.clone(), Ok(dir.clone())), &envs, false, &out).unwrap();
        assert_eq!(s.compiled, envs, "{:?}", s.failed);
        let scene = mxt_unimal::compile_unimal_env_in(&envs[0], &dir).unwrap();
        let xml = std::fs::read_to_string(out.join(format!("{}.xml", envs[0]))).unwrap();
        assert_eq!(xml, mjcf::write_mjcf(&scene));
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 6);
        std::fs::remove_dir_all(out).unwrap();
    }
}
