//! The `aviary` command: a thin CLI over the library.
fn main() {}
