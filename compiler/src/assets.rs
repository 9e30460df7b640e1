//! The data files of `assets/`, embedded at build time so the `mxt` binary
//! works from any directory. Setting `MXT_ASSETS` to a directory makes every
//! lookup read from there instead, for editing data without rebuilding.

use std::borrow::Cow;
use std::path::PathBuf;

use crate::error::{Error, Result};

/// Embedded assets: (path relative to `assets/`, contents). Add a line per data file.
macro_rules! embedded {
    ($($path:literal),* $(,)?) => { &[$(($path, include_str!(concat!("../../assets/", $path)))),*] };
}

static EMBEDDED: &[(&str, &str)] = embedded![
    // blueprints (assets/blueprints/*.toml)
    "blueprints/ant.toml",
    "blueprints/centipede.toml",
    "blueprints/claw.toml",
    "blueprints/worm.toml",
    // tasks and catalogue (assets/tasks/*.toml, assets/catalogue/*.toml)
    "tasks/push.toml",
    "tasks/reach.toml",
    "tasks/reach2_handsup.toml",
    "tasks/reach_handsup.toml",
    "tasks/reach_handsup2.toml",
    "tasks/reach_hard.toml",
    "tasks/reach_hard_handsup.toml",
    "tasks/touch.toml",
    "catalogue/divisions.toml",
    "catalogue/paper.toml",
    "catalogue/registered.toml",
    "catalogue/unimals.toml",
];

/// The contents of `assets/<path>`, and the label to use in error messages.
pub fn asset(path: &str) -> Result<(Cow<'static, str>, String)> {
    if let Some(dir) = std::env::var_os("MXT_ASSETS") {
        let full = PathBuf::from(dir).join(path);
        let text = std::fs::read_to_string(&full).map_err(|e| Error::io(&full, e))?;
        return Ok((Cow::Owned(text), full.display().to_string()));
    }
    EMBEDDED
        .iter()
        .find(|(p, _)| *p == path)
        .map(|(p, text)| (Cow::Borrowed(*text), format!("assets/{p}")))
        .ok_or_else(|| Error::invalid(format!("assets/{path}"), "no such embedded asset"))
}

/// Paths of the embedded assets under `dir/` (relative to `assets/`), sorted.
pub fn list(dir: &str) -> Vec<&'static str> {
    let prefix = format!("{}/", dir.trim_end_matches('/'));
    let mut v: Vec<_> = EMBEDDED.iter().map(|(p, _)| *p).filter(|p| p.starts_with(&prefix)).collect();
    v.sort_unstable();
    v
}
