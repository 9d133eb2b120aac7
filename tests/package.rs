//! The Debian package, checked from its installed files (`scripts/check_package.sh`): built
//! from the debug binaries this test run has, unpacked into a throwaway root, the systemd unit
//! verified there, the installed `aviary --help`, and the installed `aviary preflight --all`
//! passing against the installed sitl_mock. A few seconds: it runs in CI.

use std::process::Command;

#[test]
fn the_package_installs_into_a_throwaway_root_and_its_preflight_passes() {
    let root = env!("CARGO_MANIFEST_DIR");
    // The script packages target/debug; the sitl_mock binary comes from the workspace build.
    assert!(
        std::path::Path::new(root)
            .join("target/debug/sitl_mock")
            .is_file(),
        "build the workspace first (cargo build --workspace)"
    );
    let out = Command::new("bash")
        .arg("scripts/check_package.sh")
        .args(["--profile", "debug"])
        .current_dir(root)
        .output()
        .expect("bash runs");
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for step in [
        "systemd-analyze verify --root aviary-uav@1.service: clean",
        "installed aviary --help and preflight --help: ok",
        "installed aviary preflight --all against the installed sitl_mock: exit 0, OK 1 OK",
    ] {
        assert!(text.contains(step), "{step}: {text}");
    }
}
