//! `hips calibrate` and `hips refit` end to end on the mock rig with the oracle sensor and a
//! short preplan (fast): files written, models readable, an interrupted run resumed without
//! losing or duplicating a sample, an offline refit, and rig-file errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use hips::camera::ModelFile;
use hips::dataset::read_dataset;

const POSES: usize = 16;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hips-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The mock rig with the oracle and absolute model paths, written into `dir`.
fn rig_file(dir: &Path, extra: &str) -> PathBuf {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/mock.toml"))
            .unwrap()
            .replace(
                "../models/paper-left.cahvor",
                &models.join("paper-left.cahvor").display().to_string(),
            )
            .replace(
                "../models/paper-right.cahvor",
                &models.join("paper-right.cahvor").display().to_string(),
            )
            .replace("oracle = false", "oracle = true")
            .replace("preplan_poses = 40", &format!("preplan_poses = {POSES}"));
    let path = dir.join("rig.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

fn hips(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hips"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn calibrate_resume_and_refit_on_the_mock_rig() {
    let dir = temp_dir("calibrate");
    let rig = rig_file(&dir, "");
    let run = dir.join("run");

    // Interrupted after 5 samples (as by Ctrl-C): non-zero, says how to resume, keeps them.
    let out = hips(&[
        "calibrate",
        "--rig",
        s(&rig),
        "--out",
        s(&run),
        "--candidates",
        "4000",
        "--stop-after",
        "5",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "an interrupted run must fail");
    assert!(err.contains("--resume") && err.contains("5 of 16"), "{err}");
    assert_eq!(read_dataset(&run.join("samples.jsonl")).unwrap().len(), 5);
    assert!(run.join("plan.json").is_file());
    // A second fresh run into the same folder is refused.
    let out = hips(&["calibrate", "--rig", s(&rig), "--out", s(&run)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));

    // Resume: the rig comes from the run's plan.
    let json = dir.join("report.json");
    let out = hips(&["calibrate", "--resume", s(&run), "--json", s(&json)]);
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records = read_dataset(&run.join("samples.jsonl")).unwrap();
    assert_eq!(records.len(), POSES);
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r.index, i, "record {i} out of order or duplicated");
    }
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("plan.json")).unwrap()).unwrap();
    for (i, r) in records.iter().enumerate() {
        let goal: Vec<f64> = serde_json::from_value(plan["poses_rad"][i].clone()).unwrap();
        assert_eq!(r.goal_rad, goal, "record {i} is not plan pose {i}");
    }
    for f in [
        "left.cahvor",
        "right.cahvor",
        "report.json",
        "report.txt",
        "residuals-left.png",
        "residuals-right.png",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let left = ModelFile::read(run.join("left.cahvor")).unwrap();
    assert!(left.model.c.iter().all(|x| x.is_finite()));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rms = doc["rms_px"][0].as_f64().unwrap();
    // The oracle's noise is 0.5 px per axis: the fit's RMS residual is about 0.7 px.
    assert!(rms > 0.2 && rms < 1.5, "static RMS {rms} px");
    assert_eq!(doc["samples"][1].as_u64(), Some(POSES as u64));
    let cells = doc["left"]["coverage_cells"].as_f64().unwrap();
    assert!(cells > 0.1 && cells <= 1.0, "coverage {cells}");
    assert!(doc["left"]["condition_number"].as_f64().unwrap() > 1.0);

    // Refit offline with other settings.
    let out = hips(&[
        "refit",
        "--data",
        s(&run),
        "--fit",
        "extrinsics",
        "--robust",
        "huber:1.0",
    ]);
    assert!(
        out.status.success(),
        "refit failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let refit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("refit/report.json")).unwrap())
            .unwrap();
    assert_eq!(refit["fit"], "extrinsics");
    assert!(refit["rms_px"][0].as_f64().unwrap().is_finite());
    ModelFile::read(run.join("refit/right.cahvor")).unwrap();
    let bad = hips(&["refit", "--data", s(&run), "--robust", "tukey"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("huber:K"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rig_file_errors_name_the_field() {
    let dir = temp_dir("calibrate-rig-errors");
    let run = dir.join("run");
    // The mock arm simulates the paper arm only.
    let rig = rig_file(&dir, "").display().to_string();
    let text = std::fs::read_to_string(&rig).unwrap().replace(
        "kinematics = \"paper-arm\"",
        "kinematics = \"openmanipulator-x\"",
    );
    std::fs::write(&rig, text).unwrap();
    let out = hips(&["calibrate", "--rig", &rig, "--out", s(&run)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("arm.kinematics"), "{err}");
    // A missing nominal model file names the field and the path.
    let text = std::fs::read_to_string(&rig)
        .unwrap()
        .replace(
            "kinematics = \"openmanipulator-x\"",
            "kinematics = \"paper-arm\"",
        )
        .replace("paper-left.cahvor", "nowhere.cahvor");
    std::fs::write(&rig, text).unwrap();
    let out = hips(&["calibrate", "--rig", &rig, "--out", s(&run)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("cameras.left_model") && err.contains("nowhere.cahvor"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
