//! JPL model files: reading mrcal's and hand-written files from the vectors, exact round trips,
//! and errors for malformed files.

mod common;

use std::path::Path;

use hips::camera::{CameraModel, ModelFile, ModelKind};
use hips::HipsError;
use nalgebra::{DMatrix, Matrix5, Vector3};
use proptest::prelude::*;

/// |got − want|∞ ≤ tol · max(1, |want|∞).
fn assert_vec_close(what: &str, got: &Vector3<f64>, want: &Vector3<f64>, tol: f64) {
    let d = (got - want).amax() / want.amax().max(1.0);
    assert!(
        d <= tol,
        "{what}: got {got:?}, want {want:?}, relative diff {d:e} > {tol:e}"
    );
}

fn check_against_jpl(name: &str, file: &ModelFile, cam: &serde_json::Value, tol: f64) {
    let jpl = &cam["jpl"];
    let m = &file.model;
    for (key, got) in [
        ("C", m.c),
        ("A", m.a),
        ("H", m.h),
        ("V", m.v),
        ("O", m.o),
        ("R", m.r),
    ] {
        assert_vec_close(&format!("{name} {key}"), &got, &common::v3(&jpl[key]), tol);
    }
    match jpl.get("E") {
        Some(e) => {
            assert_vec_close(&format!("{name} E"), &m.e, &common::v3(e), tol);
            let l = jpl["linearity"].as_f64().unwrap();
            assert_eq!(m.kind, ModelKind::Cahvore { linearity: l }, "{name}");
        }
        None => assert_eq!(m.kind, ModelKind::Cahvor, "{name}"),
    }
    assert!((m.a.norm() - 1.0).abs() < 1e-15, "{name}: A not unit");
    assert!((m.o.norm() - 1.0).abs() < 1e-15, "{name}: O not unit");
    assert!(
        file.covariance.is_none(),
        "{name}: zero S must read as unknown"
    );
    assert!(file.internal_covariance.is_none(), "{name}");
}

#[test]
fn reads_every_mrcal_written_file_of_the_vectors() {
    let v = common::vectors();
    let cams = v["cameras"].as_array().unwrap();
    let mut n = 0;
    for cam in cams {
        let name = cam["name"].as_str().unwrap();
        let Some(text) = cam
            .get("cahvor_file_written_by_mrcal")
            .and_then(|t| t.as_str())
        else {
            continue;
        };
        let file = ModelFile::parse(text, Path::new(name)).unwrap();
        // mrcal writes %15.10f: every number is within 5e-11 of the JSON's full-precision one
        // (A and O then renormalised).
        check_against_jpl(name, &file, cam, 1e-10);
        let dims = &cam["image_dims_assumed"];
        let want = [
            dims[0].as_u64().unwrap() as u32,
            dims[1].as_u64().unwrap() as u32,
        ];
        assert_eq!(file.model.image_size, Some(want), "{name}");
        n += 1;
    }
    assert_eq!(n, 4, "expected four mrcal-written files in the vectors");
}

#[test]
fn reads_the_hand_written_skewed_file() {
    let v = common::vectors();
    let cam = v["cameras"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "cahvor_truth_left_raw_skewed")
        .unwrap();
    let file = ModelFile::parse(cam["cahvor_file"].as_str().unwrap(), Path::new("skewed")).unwrap();
    // 15 decimals in the file.
    check_against_jpl("skewed", &file, cam, 1e-12);
    assert_eq!(file.comment.len(), 1);
    assert!(file.comment[0].starts_with("left-camera 'truth' CAHVOR model"));
}

#[test]
fn unnormalised_a_and_o_are_normalised_on_load() {
    let text = "Model = CAHVOR = perspective, distortion\n\
        C = 9.147 -5.154 13.049\nA = 0.932 0.050 0.359\nH = 265.423 355.507 110.901\n\
        V = 36.251 2.523 367.422\nO = 0.920 0.048 0.388\nR = 0 -0.275 0.0482\n";
    let f = ModelFile::parse(text, Path::new("as_given")).unwrap();
    let v = common::vectors();
    let cam = &v["cameras"][1];
    assert_eq!(cam["name"], "cahvor_truth_left_raw_skewed");
    check_against_jpl("as_given", &f, cam, 1e-15);
    assert_eq!(f.model.image_size, None);
}

#[test]
fn model_lines_give_the_jpl_types() {
    let base = "C = 0 0 0\nA = 0 0 1\nH = 500 0 320\nV = 0 500 240\nO = 0 0 1\nR = 0 0 0\n";
    let cases = [
        ("CAHVORE1 = perspective, distortion, pupil", 1.0),
        ("CAHVORE2 = fish-eye", 0.0),
        ("CAHVORE3,0.5 = general", 0.5),
        ("CAHVORE 3 , 0.25 = general", 0.25),
        ("CAHVORE3,1.0 = general", 1.0),
        // Type 2 is L = 0 whatever the parameter says (spec §4.4).
        ("CAHVORE2,0.7 = fish-eye", 0.0),
    ];
    for (line, l) in cases {
        let text = format!("Model = {line}\n{base}E = 0.001 0 0\n");
        let f = ModelFile::parse(&text, Path::new("t")).unwrap();
        assert_eq!(f.model.kind, ModelKind::Cahvore { linearity: l }, "{line}");
        assert_eq!(f.model.e, Vector3::new(0.001, 0.0, 0.0));
    }
    // No Model line: R makes it CAHVOR, none makes it CAHV.
    let f = ModelFile::parse(base, Path::new("t")).unwrap();
    assert_eq!(f.model.kind, ModelKind::Cahvor);
    let f = ModelFile::parse(
        "C = 0 0 0\nA = 0 0 2\nH = 500 0 320\nV = 0 500 240\n",
        Path::new("t"),
    )
    .unwrap();
    assert_eq!(f.model.kind, ModelKind::Cahv);
    assert_eq!(f.model.a, Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(f.model.o, f.model.a);
}

fn expect_err(text: &str, line: usize, needle: &str) {
    match ModelFile::parse(text, Path::new("bad.cahvor")) {
        Err(HipsError::ModelFile {
            path,
            line: l,
            expected,
        }) => {
            assert_eq!(path, Path::new("bad.cahvor"));
            assert_eq!(l, line, "line of `{expected}`");
            assert!(
                expected.contains(needle),
                "`{expected}` should mention `{needle}`"
            );
            let shown = HipsError::ModelFile {
                path,
                line: l,
                expected: expected.clone(),
            }
            .to_string();
            assert!(
                shown.starts_with(&format!("bad.cahvor:{line}: expected ")),
                "{shown}"
            );
        }
        other => panic!("expected a ModelFile error at line {line}, got {other:?}"),
    }
}

const GOOD: &str = "# a comment\n\
Model = CAHVOR = perspective, distortion\n\
Dimensions = 640 480\n\
C = 0.1 0.2 0.3\n\
A = 0 0 1\n\
H = 500 0 320\n\
V = 0 500 240\n\
O = 0 0 1\n\
R = 0 -0.2 0.01\n";

#[test]
fn the_good_base_text_parses() {
    let f = ModelFile::parse(GOOD, Path::new("good")).unwrap();
    assert_eq!(f.model.image_size, Some([640, 480]));
    assert_eq!(f.comment, vec!["a comment".to_string()]);
}

#[test]
fn malformed_files_name_line_and_field() {
    // Missing field: reported one past the last line.
    expect_err(&GOOD.replace("H = 500 0 320\n", ""), 9, "H = x y z");
    expect_err(&GOOD.replace("R = 0 -0.2 0.01\n", ""), 9, "R = x y z");
    // Bad number.
    expect_err(&GOOD.replace("V = 0 500 240", "V = 0 5OO 240"), 7, "V[1]");
    // Wrong count.
    expect_err(
        &GOOD.replace("C = 0.1 0.2 0.3", "C = 0.1 0.2"),
        4,
        "3 numbers after `C =`",
    );
    expect_err(
        &GOOD.replace("C = 0.1 0.2 0.3", "C = 0.1 0.2 0.3 0.4"),
        4,
        "found 4",
    );
    // NaN and infinity.
    expect_err(&GOOD.replace("O = 0 0 1", "O = 0 NaN 1"), 8, "O[1]");
    expect_err(
        &GOOD.replace("R = 0 -0.2 0.01", "R = 0 -0.2 inf"),
        9,
        "R[2]",
    );
    // Zero axis.
    expect_err(&GOOD.replace("A = 0 0 1", "A = 0 0 0"), 5, "nonzero A");
    // Duplicate.
    expect_err(&format!("{GOOD}C = 1 2 3\n"), 10, "only one `C =`");
    // Not a key = value line.
    expect_err(
        &GOOD.replace("Dimensions = 640 480", "Dimensions 640 480"),
        3,
        "KEY = value",
    );
    expect_err(&GOOD.replace("640 480", "640"), 3, "Dimensions");
    expect_err(&GOOD.replace("CAHVOR = ", "CAHVQR = "), 2, "model type");
    expect_err(
        &GOOD.replace("CAHVOR = perspective, distortion", "CAHVORE3"),
        2,
        "linearity",
    );
    expect_err(
        &GOOD.replace("CAHVOR = perspective, distortion", "CAHVORE3,x"),
        2,
        "L",
    );
    // CAHVORE needs E; CAHVOR must not have one.
    expect_err(
        &GOOD.replace("CAHVOR = perspective, distortion", "CAHVORE1"),
        10,
        "E = x y z",
    );
    expect_err(&format!("{GOOD}E = 0 0 0\n"), 10, "no `E =` line");
}

fn s_block(n: usize, rows: usize, cols: usize) -> String {
    let mut t = String::from("S =\n");
    for i in 0..rows {
        for j in 0..cols {
            t.push_str(&format!(
                " {}",
                if i == j { (i + 1) as f64 * 1e-6 } else { 0.0 }
            ));
        }
        t.push('\n');
    }
    let _ = n;
    t
}

#[test]
fn covariance_blocks_are_read_and_checked() {
    let f = ModelFile::parse(&format!("{GOOD}{}", s_block(18, 18, 18)), Path::new("s")).unwrap();
    let s = f.covariance.unwrap();
    assert_eq!(s.shape(), (18, 18));
    assert_eq!(s[(17, 17)], 18e-6);
    assert_eq!(s[(0, 1)], 0.0);
    // Wrong number of rows: named at the S line (missing rows) or the first extra row.
    expect_err(
        &format!("{GOOD}{}Hs    = 500\n", s_block(18, 12, 18)),
        10,
        "18 rows of 18",
    );
    expect_err(
        &format!("{GOOD}{}", s_block(18, 19, 18)),
        29,
        "found 19 rows",
    );
    // Short row: named at its own line.
    expect_err(
        &format!("{GOOD}{}", s_block(18, 18, 17)),
        11,
        "18 numbers in row 1 of `S`",
    );
    // A NaN inside the matrix.
    let bad = format!("{GOOD}{}", s_block(18, 18, 18)).replacen(" 0.000001", " nan", 1);
    expect_err(&bad, 11, "row 1 of `S`");
    // S internal is 5×5.
    let si = "S internal =\n 1 0 0 0 0\n 0 1 0 0 0\n 0 0 1 0 0\n 0 0 0 1 0\n";
    expect_err(&format!("{GOOD}{si}"), 10, "5 rows of 5");
    let si = format!("{si} 0 0 0 0 2\n");
    let f = ModelFile::parse(&format!("{GOOD}{si}"), Path::new("s")).unwrap();
    let mut want = Matrix5::identity();
    want[(4, 4)] = 2.0;
    assert_eq!(f.internal_covariance, Some(want));
}

#[test]
fn internal_block_and_theta_comment_are_accepted() {
    let text = format!(
        "{GOOD}Hs    = 500\nHc    = 320\nVs    = 500\nVc    = 240\n\
         # this is hard-coded\nTheta = -1.5707963267948966 (-90.0 deg)\n"
    );
    ModelFile::parse(&text, Path::new("i")).unwrap();
    expect_err(
        &format!("{GOOD}Hs    = 500 501\n"),
        10,
        "one number after `Hs =`",
    );
    expect_err(
        &format!("{GOOD}Vc    = x\n"),
        10,
        "a finite number after `Vc =`",
    );
}

#[test]
fn scale_world_changes_c_e_and_their_covariance_only() {
    let v = common::vectors();
    let text = v["cameras"][0]["cahvor_file_written_by_mrcal"]
        .as_str()
        .unwrap();
    let mut f = ModelFile::parse(text, Path::new("cm")).unwrap();
    f.covariance = Some(DMatrix::from_element(18, 18, 1.0));
    let m = f.scale_world(0.01).unwrap();
    assert_eq!(m.model.c, f.model.c * 0.01);
    assert_eq!(m.model.h, f.model.h);
    assert_eq!(m.model.r, f.model.r);
    let s = m.covariance.unwrap();
    assert_eq!(s[(0, 0)], 1e-4);
    assert_eq!(s[(0, 5)], 0.01);
    assert_eq!(s[(5, 5)], 1.0);
    assert!(f.scale_world(0.0).is_err());
    assert!(f.scale_world(f64::NAN).is_err());
}

#[test]
fn write_is_atomic_and_reads_back() {
    let dir = common::temp_dir("model-write");
    let path = dir.join("left.cahvor");
    let v = common::vectors();
    let text = v["cameras"][1]["cahvor_file"].as_str().unwrap();
    let f = ModelFile::parse(text, Path::new("skewed")).unwrap();
    f.write(&path).unwrap();
    // Overwrite in place works too and leaves no temporary file.
    f.write(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("left.cahvor")]);
    let back = ModelFile::read(&path).unwrap();
    assert_eq!(back, f);
    let written = std::fs::read_to_string(&path).unwrap();
    assert!(
        written.contains("\nHs    = "),
        "old JPL parsers scan for `Hs    =`"
    );
    assert!(written.contains("\nTheta = -1.56458215690895"), "{written}");
    // Reading a missing file names it.
    let missing = dir.join("nope.cahvor");
    let e = ModelFile::read(&missing).unwrap_err();
    assert!(e.to_string().contains("nope.cahvor"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn unit3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, 0.2..1.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn vec3(scale: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn any_model() -> impl Strategy<Value = CameraModel> {
    (
        0usize..4,
        (vec3(1e3), unit3(), vec3(2e3), vec3(2e3), unit3()),
        (
            vec3(1.0),
            vec3(1e-2),
            -1.0..2.0f64,
            prop::option::of((1u32..8000, 1u32..8000)),
        ),
        -30i32..30,
    )
        .prop_map(|(k, (c, a, h, v, o), (r, e, l, dims), exp)| {
            // Spread C over many magnitudes so exponent notation is exercised too.
            let c = c * 10f64.powi(exp);
            let m = match k {
                0 => CameraModel::cahv(c, a, h, v),
                1 => CameraModel::cahvor(c, a, h, v, o, r),
                2 => CameraModel::cahvore(c, a, h, v, o, r, e, l),
                _ => CameraModel::cahvore(c, a, h, v, o, r, e, [0.0, 1.0][(exp & 1) as usize]),
            }
            .unwrap();
            match dims {
                Some((w, h)) => m.with_image_size(w, h),
                None => m,
            }
        })
}

fn bits(m: &CameraModel) -> Vec<u64> {
    let mut b: Vec<u64> = [m.c, m.a, m.h, m.v, m.o, m.r, m.e]
        .iter()
        .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
        .collect();
    if let ModelKind::Cahvore { linearity } = m.kind {
        b.push(linearity.to_bits());
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn write_then_read_is_bit_exact(
        m in any_model(),
        cov_seed in prop::option::of(-1e3..1e3f64),
        comment in prop::collection::vec("[ -~]{0,30}", 0..3),
    ) {
        let n = m.jpl_param_count();
        let covariance = cov_seed.map(|s| {
            DMatrix::from_fn(n, n, |i, j| s * (1.0 + i as f64) / (1.0 + j as f64) * 1e-7)
        }).filter(|c| c.iter().any(|x| *x != 0.0));
        let file = ModelFile {
            model: m,
            covariance,
            internal_covariance: cov_seed.map(|s| Matrix5::from_fn(|i, j| s + (i * 5 + j) as f64)),
            comment: comment.iter().map(|c| c.trim().to_string()).collect(),
        };
        let text = file.to_text().unwrap();
        let back = ModelFile::parse(&text, Path::new("rt")).unwrap();
        prop_assert_eq!(bits(&back.model), bits(&file.model), "{}", text);
        prop_assert_eq!(back.model.kind, file.model.kind);
        prop_assert_eq!(back.model.image_size, file.model.image_size);
        prop_assert_eq!(&back.covariance, &file.covariance);
        prop_assert_eq!(&back.comment, &file.comment);
        let want_si = file.internal_covariance.filter(|m| m.iter().any(|x| *x != 0.0));
        prop_assert_eq!(back.internal_covariance, want_si);
    }
}

#[test]
fn shipped_example_models_read_and_agree_with_the_vectors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.extension()
                .is_some_and(|e| e == "cahvor" || e == "cahvore")
        })
        .collect();
    names.sort();
    assert!(names.len() >= 5, "{names:?}");
    for p in &names {
        let f = ModelFile::read(p).unwrap();
        assert!(
            !f.comment.is_empty(),
            "{}: say where it comes from",
            p.display()
        );
        assert!(f.model.image_size.is_some(), "{}", p.display());
    }
    let cm = ModelFile::read(dir.join("truth_left_cm.cahvor")).unwrap();
    let m = ModelFile::read(dir.join("truth_left_m.cahvor")).unwrap();
    let scaled = cm.scale_world(0.01).unwrap().model;
    assert_vec_close("C (m)", &m.model.c, &scaled.c, 1e-16);
    // The cm file has 15 decimals, the m file the full JSON values.
    assert_vec_close("A", &m.model.a, &scaled.a, 1e-15);
    assert_vec_close("H", &m.model.h, &scaled.h, 1e-12);
    assert_vec_close("V", &m.model.v, &scaled.v, 1e-12);
    assert_vec_close("O", &m.model.o, &scaled.o, 1e-15);
    assert_eq!(m.model.r, scaled.r);
    let v = common::vectors();
    let left = ModelFile::read(dir.join("stereo_left_cm.cahvor")).unwrap();
    // serde_json (without `float_roundtrip`) may parse the JSON 1 ulp off.
    check_against_jpl("stereo_left", &left, &v["cameras"][0], 1e-15);
    let right = ModelFile::read(dir.join("stereo_right_cm.cahvor")).unwrap();
    check_against_jpl(
        "stereo_right",
        &right,
        &v["triangulation"]["right_camera"],
        1e-15,
    );
}

#[test]
fn unwritable_models_are_refused() {
    let m = CameraModel::cahvor(
        Vector3::zeros(),
        Vector3::z(),
        Vector3::new(500.0, 0.0, 320.0),
        Vector3::new(0.0, 500.0, 240.0),
        Vector3::z(),
        Vector3::zeros(),
    )
    .unwrap();
    let mut f = ModelFile::new(m);
    f.covariance = Some(DMatrix::identity(12, 12));
    let e = f.to_text().unwrap_err();
    assert!(e.to_string().contains("12x12 but the model has 18"), "{e}");
    f.covariance = None;
    f.model.h.y = f64::NAN;
    assert!(matches!(f.to_text(), Err(HipsError::NotFinite { .. })));
    let dir = common::temp_dir("model-unwritable");
    assert!(f.write(dir.join("x.cahvor")).is_err());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
