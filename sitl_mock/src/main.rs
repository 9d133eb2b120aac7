//! `sitl_mock` binary: thin CLI over the library.
fn main() {}
