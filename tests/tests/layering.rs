//! The workspace's layering rules (`docs/architecture.md`), checked over `cargo metadata`.
//!
//! `hips` is the core and depends on no hardware crate and no other workspace crate; `vision`,
//! `drivers` and `mock_hw` depend on `hips` and on none of each other (the tests of `drivers`
//! and `vision` may dev-depend on `mock_hw`, to run against simulated hardware); only `bin` and
//! the integration tests depend on everything.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Crates that talk to hardware or to native vision libraries: never in the core.
const HARDWARE_CRATES: &[&str] = &[
    "dynamixel2",
    "serial2",
    "v4l",
    "v4l2-sys-mit",
    "apriltag",
    "apriltag-sys",
    "nix",
    "libc",
];

/// Workspace crate name → (normal + build dependencies, dev dependencies).
fn workspace_deps() -> BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");
    let mut map = BTreeMap::new();
    for pkg in meta["packages"].as_array().expect("packages") {
        let name = pkg["name"].as_str().expect("name").to_string();
        let mut normal = BTreeSet::new();
        let mut dev = BTreeSet::new();
        for dep in pkg["dependencies"].as_array().expect("dependencies") {
            let dep_name = dep["name"].as_str().expect("dep name").to_string();
            if dep["kind"].as_str() == Some("dev") {
                dev.insert(dep_name);
            } else {
                normal.insert(dep_name);
            }
        }
        map.insert(name, (normal, dev));
    }
    map
}

const WORKSPACE: &[&str] = &[
    "hips",
    "vision",
    "drivers",
    "mock_hw",
    "hips-study",
    "hips-bin",
];

#[test]
fn the_core_depends_on_no_hardware_and_no_workspace_crate() {
    let deps = workspace_deps();
    let (normal, _) = &deps["hips"];
    for bad in HARDWARE_CRATES.iter().chain(WORKSPACE.iter()) {
        assert!(!normal.contains(*bad), "hips must not depend on {bad}");
    }
}

#[test]
fn edge_crates_depend_on_the_core_only() {
    let deps = workspace_deps();
    for edge in ["vision", "drivers", "mock_hw"] {
        let (normal, dev) = &deps[edge];
        assert!(normal.contains("hips"), "{edge} must depend on hips");
        for other in WORKSPACE.iter().filter(|w| **w != "hips") {
            assert!(
                !normal.contains(*other),
                "{edge} must not depend on {other}"
            );
            // The one sideways edge allowed: tests and benches of an edge crate may run it
            // against the simulated hardware (the driver against the servo emulator).
            if *other != "mock_hw" {
                assert!(
                    !dev.contains(*other),
                    "{edge} must not dev-depend on {other}"
                );
            }
        }
        // …but the simulation never depends on what it checks, not even in its tests.
        if edge == "mock_hw" {
            assert!(!dev.contains("drivers") && !dev.contains("vision"));
        }
    }
}

#[test]
fn the_study_sits_on_the_simulation_and_only_the_application_uses_it() {
    let deps = workspace_deps();
    let (normal, _) = &deps["hips-study"];
    for needed in ["hips", "mock_hw", "vision"] {
        assert!(
            normal.contains(needed),
            "hips-study must depend on {needed}"
        );
    }
    assert!(
        !normal.contains("drivers") && !normal.contains("hips-bin"),
        "hips-study runs on simulated hardware only"
    );
    for (name, (normal, dev)) in &deps {
        if name != "hips-bin" && name != "hips-integration-tests" {
            assert!(
                !normal.contains("hips-study") && !dev.contains("hips-study"),
                "{name} must not depend on hips-study"
            );
        }
    }
}

#[test]
fn nothing_depends_on_the_application() {
    let deps = workspace_deps();
    for (name, (normal, dev)) in &deps {
        assert!(
            !normal.contains("hips-bin"),
            "{name} must not depend on hips-bin"
        );
        // Only the cross-crate test crate, which dev-depends on everything, may test it.
        if name != "hips-integration-tests" {
            assert!(
                !dev.contains("hips-bin"),
                "{name} must not dev-depend on hips-bin"
            );
        }
    }
}

#[test]
fn the_mock_has_its_own_packet_codec() {
    let deps = workspace_deps();
    let (normal, dev) = &deps["mock_hw"];
    assert!(
        !normal.contains("dynamixel2") && !dev.contains("dynamixel2"),
        "the servo emulator must not share the driver's protocol crate"
    );
}
