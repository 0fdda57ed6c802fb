//! `hips sim-study --rig`: the study through a mock rig's own HIPS loop writes the study's
//! JSON with its five methods, HIPS beats the flight standard on the SO-101, and options that
//! belong to the paper study are refused.

use std::path::PathBuf;
use std::process::Command;

fn rig(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../rigs")
        .join(file)
}

fn hips(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hips"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn so101_study_writes_the_five_methods_and_online_beats_the_flight_standard() {
    let json = std::env::temp_dir().join(format!("hips-rig-study-{}.json", std::process::id()));
    let so101 = rig("so101-mock.toml");
    let out = hips(&[
        "sim-study".as_ref(),
        "--rig".as_ref(),
        so101.as_os_str(),
        "--oracle".as_ref(),
        "--candidates".as_ref(),
        "2000".as_ref(),
        "--targets".as_ref(),
        "2".as_ref(),
        "--seeds".as_ref(),
        "1".as_ref(),
        "--json".as_ref(),
        json.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    assert_eq!(doc["variant"], "rig:mock so101");
    assert_eq!(doc["seed"], 1);
    assert_eq!(doc["targets"], 2);
    assert_eq!(doc["sensor"], "oracle");
    let m = &doc["methods"];
    for k in [
        "standard",
        "static",
        "static_paper",
        "online",
        "online_paper",
    ] {
        let errors = m[k]["errors_mm"].as_array().map(|a| a.len());
        assert_eq!(errors, Some(2), "{k}: {}", m[k]);
        for f in ["mean_mm", "sigma3_mm", "max_mm"] {
            assert!(m[k][f].as_f64().is_some_and(f64::is_finite), "{k}.{f}");
        }
        assert_eq!(m[k]["failures"].as_array().map(|a| a.len()), Some(0), "{k}");
    }
    let mean = |k: &str| m[k]["mean_mm"].as_f64().unwrap_or(f64::NAN);
    // Measured (seed 1, 2 targets, 2000 candidates): standard ≈ 29 mm, online ≈ 4 mm.
    assert!(
        mean("standard") > mean("online"),
        "standard {} mm, online {} mm",
        mean("standard"),
        mean("online")
    );
    assert!(mean("online") < 10.0, "online {} mm", mean("online"));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("rig:mock so101") && table.contains("online_paper"),
        "{table}"
    );
}

#[test]
fn paper_study_options_and_real_rigs_are_refused() {
    let so101 = rig("so101-mock.toml");
    let so101 = so101.to_str().unwrap();
    let real = rig("so101.toml");
    let cases: [(&[&str], &str); 4] = [
        // `--targets` is a count with --rig.
        (&["--rig", so101, "--targets", "1,2"], "how many targets"),
        (&["--rig", so101, "--variant", "drift"], "--variant"),
        // A rig with real servos has no truth to score against.
        (&["--rig", real.to_str().unwrap()], "arm.driver = \"mock\""),
        // --oracle belongs to --rig.
        (&["--oracle"], "--rig"),
    ];
    for (args, expected) in cases {
        let all: Vec<&std::ffi::OsStr> = std::iter::once(&"sim-study")
            .chain(args)
            .map(std::ffi::OsStr::new)
            .collect();
        let out = hips(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} ran");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}
