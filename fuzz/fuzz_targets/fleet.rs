//! Fuzz target `fleet`: a thin call into the library function the corpus replay test
//! (`tests/fuzz_corpus.rs`) also runs, so the code fuzzed is the code run.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    aviary::fuzzing::fleet(data);
});
