//! `MXT_GPU_SOURCE_HASH`: the key of the on-disk kernel cache
//! (`kernel_cache_dir` in lib.rs). CubeCL keys a cached kernel by its name
//! and launch settings, not by its code, so a changed kernel would load the
//! old one's compiled form; a hash of everything the kernels are compiled
//! from (this crate's sources, those of the path dependencies whose
//! constants they take, and those of the device environment runtime
//! `mxt-gpu-env`, whose kernels share the cache) gives every build of the
//! kernels a directory of its own.

use std::path::{Path, PathBuf};

fn main() {
    let dirs = ["src", "../sim/src", "../scene/src", "../gpu_env/src", "../compiler/src/mtg.rs"];
    let mut files = Vec::new();
    for d in dirs {
        println!("cargo:rerun-if-changed={d}");
        let p = Path::new(d);
        if p.is_file() {
            files.push(p.to_path_buf());
        } else {
            walk(p, &mut files);
        }
    }
    files.sort();
    // FNV-1a over each file's path and bytes.
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for f in &files {
        let bytes = std::fs::read(f).unwrap_or_default();
        for b in f.to_string_lossy().bytes().chain(bytes) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }
    println!("cargo:rustc-env=MXT_GPU_SOURCE_HASH={h:016x}");
}

/// Every `.rs` file under `dir` (none when it does not exist: a published crate).
fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}
