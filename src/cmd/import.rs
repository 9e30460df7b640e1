//! `mxt import FILE... --out DIR`: reads MJCF files and writes, per file,
//! `DIR/<stem>.xml` (the scene re-emitted: explicit attributes, radians, no
//! defaults relied upon) and `DIR/<stem>.mtg.json` (its morphology-task
//! graph), each atomically. Every file is read before anything is written,
//! so a bad file leaves the output folder untouched.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{mjcf, mtg};

#[derive(clap::Args)]
pub struct Args {
    /// MJCF files to import.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/imported")]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let written = import(&args.files, &args.out)?;
    println!("imported {} files ({} outputs) into {}", args.files.len(), written.len(), args.out.display());
    Ok(())
}

/// Imports `files` into `out`; returns the paths written, in order.
pub fn import(files: &[PathBuf], out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut stems = HashSet::new();
    let mut outputs = Vec::new();
    for f in files {
        let stem = f.file_stem().map(|s| s.to_string_lossy().into_owned()).filter(|s| !s.is_empty());
        let Some(stem) = stem else { bail!("{}: not a file name", f.display()) };
        if !stems.insert(stem.clone()) {
            bail!("{}: another input has the same name '{stem}'; outputs would collide", f.display());
        }
        let scene = mjcf::read_mjcf_file(f)?;
        let graph = mtg::build_mtg(&scene).with_context(|| format!("{}: building the MTG", f.display()))?;
        outputs.push((out.join(format!("{stem}.xml")), mjcf::write_mjcf(&scene)));
        outputs.push((out.join(format!("{stem}.mtg.json")), graph.to_json()));
    }
    let mut written = Vec::with_capacity(outputs.len());
    for (path, text) in outputs {
        write_atomic(&path, text.as_bytes())?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mxt-import-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn imports_a_unimal_fixture_to_a_reemitted_model_and_its_mtg() {
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/unimals");
        let mut xmls: Vec<PathBuf> = std::fs::read_dir(&fixtures)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "xml"))
            .collect();
        xmls.sort();
        let input = xmls[0].clone();
        let out = scratch("ok");
        let written = import(std::slice::from_ref(&input), &out).unwrap();
        let stem = input.file_stem().unwrap().to_string_lossy().into_owned();
        assert_eq!(written, vec![out.join(format!("{stem}.xml")), out.join(format!("{stem}.mtg.json"))]);
        let original = mjcf::read_mjcf_file(&input).unwrap();
        let reemitted = mjcf::read_mjcf_file(&written[0]).unwrap();
        assert_eq!(reemitted, original);
        let graph = mtg::Mtg::from_json(&std::fs::read_to_string(&written[1]).unwrap(), "mtg").unwrap();
        assert_eq!(graph, mtg::build_mtg(&original).unwrap());
        std::fs::remove_dir_all(out).unwrap();
    }

    #[test]
    fn a_bad_file_writes_nothing_and_names_the_problem() {
        let out = scratch("bad");
        let good = out.join("good.xml");
        std::fs::write(&good, "<mujoco><worldbody><body name=\"torso\"><freejoint/><geom size=\"0.1\"/></body></worldbody></mujoco>")
            .unwrap();
        let bad = out.join("bad.xml");
        std::fs::write(&bad, "<mujoco><worldbody><geom size=\"0.1\" colour=\"red\"/></worldbody></mujoco>").unwrap();
        let dest = out.join("dest");
        let err = format!("{:#}", import(&[good, bad], &dest).unwrap_err());
        assert!(err.contains("bad.xml") && err.contains("colour"), "{err}");
        assert!(!dest.exists());
        std::fs::remove_dir_all(out).unwrap();
    }
}
