//! Runs the `hips` binary's `model` subcommands and checks their output against the shared
//! vectors, including the `none` lines that keep output aligned with input.

#[path = "../../hips/tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use hips::camera::ModelFile;

fn hips(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hips"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A command that fails before reading stdin closes it: a broken pipe here is fine, the
    // exit status and stderr tell what happened.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    child.wait_with_output().unwrap()
}

fn ok_stdout(args: &[&str], stdin: &str) -> String {
    let out = hips(args, stdin);
    assert!(
        out.status.success(),
        "hips {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

fn numbers(line: &str) -> Vec<f64> {
    line.split(',').map(|s| s.parse().unwrap()).collect()
}

/// The vectors' camera written as a full-precision model file.
fn model_file(dir: &Path, cam: &serde_json::Value) -> String {
    let name = cam["name"].as_str().unwrap();
    let path = dir.join(format!("{name}.cahvor"));
    ModelFile::new(common::model_of(cam)).write(&path).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn info_describes_the_shipped_models() {
    let m = models_dir();
    let out = ok_stdout(
        &[
            "model",
            "info",
            m.join("truth_left_m.cahvor").to_str().unwrap(),
        ],
        "",
    );
    assert!(out.contains("model:         CAHVOR"), "{out}");
    assert!(out.contains("image size:    610 x 332 px"), "{out}");
    assert!(out.contains("hs, vs (px):   340.78091785382"), "{out}");
    assert!(out.contains("theta (deg):   -89.6439542923"), "{out}");
    assert!(out.contains("field of view: "), "{out}");
    assert!(
        out.contains("C:             0.09147 -0.05154 0.13049"),
        "{out}"
    );
    // A cm file converted to metres shows the same centre.
    let cm = m.join("truth_left_cm.cahvor");
    let out = ok_stdout(
        &[
            "model",
            "info",
            cm.to_str().unwrap(),
            "--length-unit-m",
            "0.01",
        ],
        "",
    );
    assert!(out.contains("C:             0.09147"), "{out}");
    // The fisheye sees more than 180° across its diagonal, and is noncentral.
    let out = ok_stdout(
        &[
            "model",
            "info",
            m.join("fisheye_L0_m.cahvore").to_str().unwrap(),
        ],
        "",
    );
    assert!(out.contains("linearity L = 0"), "{out}");
    assert!(out.contains("noncentral:    yes"), "{out}");
    let fov = out
        .lines()
        .find(|l| l.starts_with("field of view:"))
        .unwrap();
    let diag: f64 = fov
        .split(", ")
        .nth(2)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(diag > 180.0, "{fov}");
    // A malformed file: the error names file and line.
    let dir = common::temp_dir("cli-info");
    let bad = dir.join("bad.cahvor");
    std::fs::write(&bad, "Model = CAHVOR = x\nC = 1 2\n").unwrap();
    let out = hips(&["model", "info", bad.to_str().unwrap()], "");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.cahvor:2: expected 3 numbers after `C =`"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn project_matches_the_vectors_and_keeps_lines_aligned() {
    let v = common::vectors();
    let dir = common::temp_dir("cli-project");
    for cam in v["cameras"].as_array().unwrap() {
        let name = cam["name"].as_str().unwrap();
        let file = model_file(&dir, cam);
        let model = common::model_of(cam);
        let recs = cam["projections"].as_array().unwrap();
        let behind = model.c - 2.0 * model.a;
        let l1 = matches!(model.kind, hips::camera::ModelKind::Cahvore { linearity } if linearity == 1.0);
        let cahvor = matches!(model.kind, hips::camera::ModelKind::Cahvor);
        let mut input = String::from("# x,y,z\n");
        for (i, r) in recs.iter().enumerate() {
            let p = common::v3(&r["P_world"]);
            input.push_str(&format!("{},{},{}\n", p.x, p.y, p.z));
            if i == 2 {
                // A point straight behind the camera, then a blank line.
                input.push_str(&format!("{} {} {}\n\n", behind.x, behind.y, behind.z));
            }
        }
        let out = ok_stdout(&["model", "project", &file], &input);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), recs.len() + 3, "{name}: {out}");
        assert_eq!(lines[0], "# x,y,z");
        // Behind the camera: no pixel for CAHVOR (p′·A ≤ 0) and CAHVORE L = 1 (θ > 90°).
        if cahvor || l1 {
            assert_eq!(lines[4], "none", "{name}");
        }
        assert_eq!(lines[5], "", "{name}");
        let tol = if cahvor { 1e-9 } else { 1e-8 };
        let mut k = 1;
        for r in recs {
            if k == 4 {
                k = 6;
            }
            let q = numbers(lines[k]);
            let want = common::v2(&r["q"]);
            assert!(
                (q[0] - want.x).abs() <= tol && (q[1] - want.y).abs() <= tol,
                "{name} line {k}: {q:?} vs {want:?}"
            );
            k += 1;
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unproject_matches_the_vectors() {
    let v = common::vectors();
    let dir = common::temp_dir("cli-unproject");
    for cam in v["cameras"].as_array().unwrap() {
        let name = cam["name"].as_str().unwrap();
        let file = model_file(&dir, cam);
        let recs = cam["unprojections"].as_array().unwrap();
        let input: String = recs
            .iter()
            .map(|r| {
                let q = common::v2(&r["q"]);
                format!("{},{}\n", q.x, q.y)
            })
            .collect();
        let out = ok_stdout(&["model", "unproject", &file], &input);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), recs.len(), "{name}");
        for (line, r) in lines.iter().zip(recs) {
            let x = numbers(line);
            assert_eq!(x.len(), 6, "{line}");
            let o = common::v3(&r["ray_origin_world"]);
            let d = common::v3(&r["ray_dir_world"]);
            for i in 0..3 {
                assert!(
                    (x[i] - o[i]).abs() <= 1e-12 * o.amax().max(1.0),
                    "{name} origin {line}"
                );
                assert!(
                    (x[3 + i] - d[i]).abs() <= 1e-10,
                    "{name} dir {line} vs {d:?}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn check_triangulation(method: &str, point_key: &str, cov_key: &str, cov_tol: f64) {
    let v = common::vectors();
    let m = models_dir();
    let (l, r) = (
        m.join("stereo_left_cm.cahvor"),
        m.join("stereo_right_cm.cahvor"),
    );
    let cases = v["triangulation"]["cases"].as_array().unwrap();
    let mut input = String::new();
    for (i, c) in cases.iter().enumerate() {
        let (ql, qr) = (
            common::v2(&c["q_left_noisy"]),
            common::v2(&c["q_right_noisy"]),
        );
        input.push_str(&format!("{},{},{},{}\n", ql.x, ql.y, qr.x, qr.y));
        if i == 0 {
            // Rays that diverge: the right pixel far to the right.
            input.push_str(&format!("{},{},{},{}\n", ql.x, ql.y, qr.x + 400.0, qr.y));
        }
    }
    let out = ok_stdout(
        &[
            "model",
            "triangulate",
            l.to_str().unwrap(),
            r.to_str().unwrap(),
            "--method",
            method,
            "--sigma-px",
            "0.5",
        ],
        &input,
    );
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), cases.len() + 1);
    assert_eq!(lines[1], "none");
    let rows = lines
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 1)
        .map(|(_, l)| *l);
    for (line, c) in rows.zip(cases) {
        let x = numbers(line);
        assert_eq!(x.len(), 9, "{line}");
        let p = common::v3(&c[point_key]);
        for i in 0..3 {
            assert!((x[i] - p[i]).abs() <= 1e-8, "{method}: {line} vs {p:?}");
        }
        let cov = common::mat(&c[cov_key]);
        let scale = cov.abs().max();
        let unique = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
        for (k, (i, j)) in unique.iter().enumerate() {
            let d = (x[3 + k] - cov[(*i, *j)]).abs() / scale;
            assert!(
                d <= cov_tol,
                "{method} cov ({i},{j}): {} vs {}",
                x[3 + k],
                cov[(*i, *j)]
            );
        }
    }
}

#[test]
fn triangulate_optimal_matches_the_vectors() {
    check_triangulation("optimal", "optimal_world", "cov_optimal_world_cm2", 1e-8);
}

#[test]
fn triangulate_midpoint_matches_the_vectors() {
    // The vectors' midpoint covariance is a numerical derivative.
    check_triangulation("midpoint", "midpoint_world", "cov_midpoint_world_cm2", 1e-6);
}

#[test]
fn malformed_input_lines_are_errors_naming_the_line() {
    let m = models_dir().join("truth_left_m.cahvor");
    let m = m.to_str().unwrap();
    for (input, needle) in [
        ("0.6,0,0.3\n0.6,x,0.3\n", "stdin line 2"),
        ("0.6,0,0.3\n\n0.6,0\n", "stdin line 3"),
        ("nan,0,0.3\n", "stdin line 1"),
    ] {
        let out = hips(&["model", "project", m], input);
        assert!(!out.status.success(), "{input:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{input:?}: {err}");
    }
    let out = hips(&["model", "unproject", m], "1 2 3\n");
    assert!(String::from_utf8_lossy(&out.stderr).contains("stdin line 1: expected `u,v`"));
    let out = hips(&["model", "triangulate", m, m, "--sigma-px", "-1"], "");
    assert!(!out.status.success());
}

#[test]
fn triangulate_adds_the_model_covariance_when_asked() {
    use hips::camera::triangulate::{model_covariance, triangulate_optimal};
    let v = common::vectors();
    let m = models_dir();
    let dir = common::temp_dir("cli-modelcov");
    let mut paths = Vec::new();
    let mut files = Vec::new();
    for name in ["stereo_left_cm.cahvor", "stereo_right_cm.cahvor"] {
        let mut f = ModelFile::read(m.join(name)).unwrap();
        // 0.1 cm on C, 1 px on H and V, 1e-3 on A, O, R (variances on the diagonal).
        let sd = [0.1, 1e-3, 1.0, 1.0, 1e-3, 1e-3];
        f.covariance = Some(nalgebra::DMatrix::from_fn(18, 18, |i, j| {
            if i == j {
                sd[i / 3] * sd[i / 3]
            } else {
                0.0
            }
        }));
        let p = dir.join(name);
        f.write(&p).unwrap();
        paths.push(p.to_str().unwrap().to_string());
        files.push(f);
    }
    let c = &v["triangulation"]["cases"][3];
    let (ql, qr) = (
        common::v2(&c["q_left_noisy"]),
        common::v2(&c["q_right_noisy"]),
    );
    let input = format!("{},{},{},{}\n", ql.x, ql.y, qr.x, qr.y);
    let args = ["model", "triangulate", &paths[0], &paths[1]];
    let plain = numbers(ok_stdout(&args, &input).trim());
    let mut with = args.to_vec();
    with.push("--with-model-covariance");
    let both = numbers(ok_stdout(&with, &input).trim());
    let (l, r) = (&files[0].model, &files[1].model);
    let t = triangulate_optimal(l, r, &ql, &qr, 0.5).unwrap();
    let extra = model_covariance(
        l,
        r,
        &t.point,
        files[0].covariance.as_ref(),
        files[1].covariance.as_ref(),
    )
    .unwrap();
    assert!(
        extra.trace() > 0.1 * t.covariance.trace(),
        "model term too small to test"
    );
    let unique = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    for (k, (i, j)) in unique.iter().enumerate() {
        let want = t.covariance[(*i, *j)] + extra[(*i, *j)];
        assert!(
            (both[3 + k] - want).abs() <= 1e-12 * want.abs().max(1e-6),
            "{k}"
        );
        assert!(
            (plain[3 + k] - t.covariance[(*i, *j)]).abs() <= 1e-12,
            "{k}"
        );
    }
    assert_eq!(&both[..3], &plain[..3]);
    // Models without S: the flag is refused, naming the file.
    let no_s = m.join("stereo_left_cm.cahvor");
    let out = hips(
        &[
            "model",
            "triangulate",
            no_s.to_str().unwrap(),
            &paths[1],
            "--with-model-covariance",
        ],
        &input,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("stereo_left_cm.cahvor: no covariance S"));
    std::fs::remove_dir_all(&dir).unwrap();
}
