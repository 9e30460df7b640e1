//! The short fuzz run of CI (stable Rust, no libFuzzer): the committed corpus
//! of the `read_mjcf` fuzz target (`fuzz/corpus/read_mjcf/`, docs/fuzzing.md)
//! replayed through the target's checks, then a bounded number of seeded
//! random mutations of it (byte flips, insertions, deletions, splices,
//! truncations).

#[path = "hostile/cases.rs"]
mod cases;

use std::panic::{catch_unwind, AssertUnwindSafe};

use cases::Rng;
use mxt_compiler::{compiled, mjcf};

/// What the fuzz target (`fuzz/fuzz_targets/read_mjcf.rs`) checks.
fn target(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scene) = mjcf::read_mjcf_str(text, "fuzz.xml") else { return };
    let xml = mjcf::write_mjcf(&scene);
    let back = mjcf::read_mjcf_str(&xml, "fuzz-reemitted.xml").expect("re-emitted MJCF reads back");
    assert_eq!(back, scene);
    let _ = compiled::compile(&scene);
}

fn corpus() -> Vec<(String, Vec<u8>)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/read_mjcf");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("fuzz corpus at {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(files.len() >= 50, "{} files in the fuzz corpus {}", files.len(), dir.display());
    files.into_iter().map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap())).collect()
}

fn mutate(rng: &mut Rng, pool: &[(String, Vec<u8>)]) -> Vec<u8> {
    const BYTES: &[u8] = b"<>\"'=/ 0.-e9xq&;#\n\0\xff";
    let mut b = pool[rng.below(pool.len())].1.clone();
    for _ in 0..1 + rng.below(6) {
        let k = rng.below(b.len() + 1);
        match rng.below(6) {
            0 if k < b.len() => b[k] = rng.next() as u8,
            1 if k < b.len() => b[k] = BYTES[rng.below(BYTES.len())],
            2 => b.insert(k, BYTES[rng.below(BYTES.len())]),
            3 => {
                let len = rng.below(64).min(b.len() - k);
                b.drain(k..k + len);
            }
            4 => {
                // A span of another input spliced in (cross-over).
                let other = &pool[rng.below(pool.len())].1;
                let at = rng.below(other.len() + 1);
                let len = rng.below(256).min(other.len() - at);
                b.splice(k..k, other[at..at + len].iter().copied());
            }
            _ => b.truncate(k),
        }
    }
    b
}

#[test]
fn fuzz_corpus_replays_and_random_mutations_never_panic() {
    let pool = corpus();
    let mut failures = Vec::new();
    for (name, data) in &pool {
        if catch_unwind(AssertUnwindSafe(|| target(data))).is_err() {
            failures.push(format!("corpus file {name}"));
        }
    }
    let mut rng = Rng::new(20_000);
    for i in 0..20_000 {
        let data = mutate(&mut rng, &pool);
        if catch_unwind(AssertUnwindSafe(|| target(&data))).is_err() {
            failures.push(format!("mutation {i}: {:?}", String::from_utf8_lossy(&data[..data.len().min(300)])));
        }
    }
    assert!(failures.is_empty(), "{} inputs panicked:\n{}", failures.len(), failures.join("\n"));
}
