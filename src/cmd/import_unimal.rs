//! `mxt import-unimal FILE... --out DIR`.
//!
//! Imports MetaMorph unimal MJCF files as agents (crate mxt-unimal, conventions
//! in docs/unimal.md) and writes, per file, `DIR/<stem>.xml` (the agent's MJCF
//! with the unimal conventions applied) and `DIR/<stem>.mtg.json` (its
//! morphology graph, without a task). Every file is imported before anything is
//! written, so one bad file leaves the output directory untouched.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{mjcf, mtg};

#[derive(clap::Args)]
pub struct Args {
    /// Unimal MJCF files (e.g. `floor-5506-0-2-01-15-36-43.xml`).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let written = import_files(&args.files, &args.out)?;
    println!("imported {} unimals ({} files) into {}", args.files.len(), written.len(), args.out.display());
    Ok(())
}

/// Imports `files` and writes their MJCF and MTG into `out`; returns the paths written.
pub fn import_files(files: &[PathBuf], out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut by_stem: BTreeMap<String, &Path> = BTreeMap::new();
    let mut outputs = Vec::with_capacity(files.len());
    for f in files {
        let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).with_context(|| format!("{}: no file name", f.display()))?;
        if let Some(prev) = by_stem.insert(stem.clone(), f) {
            bail!("{} and {} would both be written as {stem}.xml", prev.display(), f.display());
        }
        let agent = mxt_unimal::import_unimal(f)?;
        let xml = mjcf::write_mjcf(&agent.scene);
        let graph = mtg::build_mtg(&agent.scene).with_context(|| format!("MTG of {}", f.display()))?.to_json();
        outputs.push((stem, xml, graph));
    }
    let mut written = Vec::with_capacity(2 * outputs.len());
    for (stem, xml, graph) in outputs {
        for (ext, bytes) in [("xml", xml.as_bytes()), ("mtg.json", graph.as_bytes())] {
            let path = out.join(format!("{stem}.{ext}"));
            write_atomic(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals").join(name)
    }

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mxt-import-unimal-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn writes_the_agent_mjcf_and_mtg_per_file() {
        let files = [fixture("floor-5506-3-10-01-14-19-06.xml"), fixture("mvt-5506-1-13-17-12-03-16.xml")];
        let out = tmp("ok");
        let written = import_files(&files, &out).unwrap();
        assert_eq!(written.len(), 4);
        for f in &files {
            let stem = f.file_stem().unwrap().to_str().unwrap();
            let agent = mxt_unimal::import_unimal(f).unwrap();
            let xml = std::fs::read_to_string(out.join(format!("{stem}.xml"))).unwrap();
            assert_eq!(xml, mjcf::write_mjcf(&agent.scene));
            assert_eq!(mjcf::read_mjcf_str(&xml, stem).unwrap(), agent.scene);
            let json = std::fs::read_to_string(out.join(format!("{stem}.mtg.json"))).unwrap();
            let graph = mtg::Mtg::from_json(&json, stem).unwrap();
            assert_eq!(graph, mtg::build_mtg(&agent.scene).unwrap());
            assert_eq!(graph.action_dim, agent.scene.actuators.len());
        }
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 4, "no temporary files left");
        std::fs::remove_dir_all(out).unwrap();
    }

    #[test]
    fn a_bad_file_or_a_stem_clash_writes_nothing() {
        let out = tmp("bad");
        let good = fixture("floor-5506-3-10-01-14-19-06.xml");
        let missing = fixture("floor-0-0.xml");
        let e = format!("{:#}", import_files(&[good.clone(), missing], &out).unwrap_err());
        assert!(e.contains("floor-0-0.xml"), "{e}");
        let e = format!("{:#}", import_files(&[good.clone(), good], &out).unwrap_err());
        assert!(e.contains("floor-5506-3-10-01-14-19-06.xml") && e.contains("both"), "{e}");
        assert!(!out.exists());
    }
}
