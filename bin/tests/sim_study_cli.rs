//! `hips sim-study` from the command line: the JSON document of the issue, added On-Line
//! weightings under their own names, and clear refusals of bad options.

use std::process::Command;

fn hips(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hips"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn two_noise_free_targets_write_the_documented_json() {
    let json = std::env::temp_dir().join(format!("hips-study-{}.json", std::process::id()));
    let path = json.to_str().unwrap();
    let out = hips(&[
        "sim-study",
        "--paper-only",
        "--targets",
        "22,33",
        "--sigma-px",
        "0",
        "--online-weights",
        "linear:2",
        "--json",
        path,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    assert_eq!(doc["variant"], "paper");
    assert_eq!(doc["seed"], 1);
    assert_eq!(doc["targets"], 2);
    let m = &doc["methods"];
    let mean = |k: &str| m[k]["mean_mm"].as_f64().unwrap_or(f64::NAN);
    for k in ["standard", "static_paper", "online_paper", "online_linear2"] {
        assert_eq!(
            m[k]["errors_mm"].as_array().map(|a| a.len()),
            Some(2),
            "{k}"
        );
        assert!(m[k]["sigma3_mm"].as_f64().is_some() && m[k]["max_mm"].as_f64().is_some());
    }
    // Noise-free, the paper's ordering holds target by target.
    assert!(mean("standard") > 10.0, "standard {}", mean("standard"));
    assert!(
        mean("online_paper") < mean("static_paper"),
        "{} vs {}",
        mean("online_paper"),
        mean("static_paper")
    );
    assert!(
        mean("online_paper") < 1.5,
        "online_paper {}",
        mean("online_paper")
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("online_linear2"), "{table}");
}

#[test]
fn bad_options_are_refused_by_name() {
    let out = hips(&[
        "sim-study",
        "--online-weights",
        "cubic:2",
        "--targets",
        "22",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cubic:2") && err.contains("linear:S"), "{err}");
    let out = hips(&["sim-study", "--sigma-px=-1", "--targets", "22"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--sigma-px"));
    let out = hips(&["sim-study", "--backlash-takeup-deg=-0.5", "--targets", "22"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--backlash-takeup-deg"));
}

#[test]
fn backlash_take_up_is_reported_in_the_table_and_the_json() {
    let dir = std::env::temp_dir().join(format!("hips-takeup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("s.json");
    let out = hips(&[
        "sim-study",
        "--paper-only",
        "--targets",
        "22",
        "--backlash-takeup-deg",
        "0.5",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("takes up backlash") && table.contains("0.5°"),
        "{table}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["backlash_takeup_deg"], 0.5);
    let _ = std::fs::remove_dir_all(&dir);
}
