//! The fuzz corpora (`fuzz/corpus/TARGET/`, minimised by `cargo fuzz cmin`) replayed on stable
//! through the same library functions the fuzz targets call (`aviary::fuzzing`,
//! `sitl_mock::fuzzing`): every input the fuzzer ever kept, including the crashes it found, stays
//! a regression test. A missing or empty corpus directory fails, so this cannot pass vacuously.

use std::path::{Path, PathBuf};

/// Every fuzz target with the function its body calls.
const TARGETS: [(&str, fn(&[u8])); 6] = [
    ("swarm_decode", aviary::fuzzing::swarm_decode),
    ("mock_codec", sitl_mock::fuzzing::codec),
    ("driver", aviary::fuzzing::driver),
    ("tlog", aviary::fuzzing::tlog),
    ("fleet", aviary::fuzzing::fleet),
    ("scenario", aviary::fuzzing::scenario),
];

fn corpus_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus")
}

fn inputs(target: &str) -> Vec<PathBuf> {
    let dir = corpus_root().join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: empty corpus", dir.display());
    files
}

#[test]
fn every_target_has_a_corpus_and_every_corpus_a_target() {
    for (t, _) in TARGETS {
        inputs(t);
    }
    for e in std::fs::read_dir(corpus_root()).expect("fuzz/corpus") {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(
            TARGETS.iter().any(|(t, _)| *t == name),
            "fuzz/corpus/{name} belongs to no target"
        );
    }
    let targets = std::fs::read_dir(corpus_root().join("../fuzz_targets")).expect("fuzz_targets");
    assert_eq!(
        targets.count(),
        TARGETS.len(),
        "a fuzz target is not replayed here"
    );
}

fn replay(target: &str) {
    let f = TARGETS.iter().find(|(t, _)| *t == target).unwrap().1;
    for path in inputs(target) {
        let data = std::fs::read(&path).unwrap();
        if let Err(e) = std::panic::catch_unwind(|| f(&data)) {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!("{}: {msg}", path.display());
        }
    }
}

#[test]
fn swarm_decode_corpus() {
    replay("swarm_decode");
}

#[test]
fn mock_codec_corpus() {
    replay("mock_codec");
}

#[test]
fn driver_corpus() {
    replay("driver");
}

#[test]
fn tlog_corpus() {
    replay("tlog");
}

#[test]
fn fleet_corpus() {
    replay("fleet");
}

#[test]
fn scenario_corpus() {
    replay("scenario");
}
