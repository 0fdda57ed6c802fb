//! The minimal parametrisation (spec §8): it reproduces the model, and its Jacobian matches
//! central finite differences.

mod common;

use common::*;
use hips::camera::{CameraModel, FitSet, ModelKind, ModelParams, ParamSpec};
use hips::HipsError;
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SPECS: [ParamSpec; 5] = [
    ParamSpec {
        fit: FitSet::All,
        fit_skew: true,
        fit_e: true,
    },
    ParamSpec {
        fit: FitSet::All,
        fit_skew: false,
        fit_e: false,
    },
    ParamSpec {
        fit: FitSet::Linear,
        fit_skew: true,
        fit_e: false,
    },
    ParamSpec {
        fit: FitSet::Linear,
        fit_skew: false,
        fit_e: false,
    },
    ParamSpec {
        fit: FitSet::Extrinsics,
        fit_skew: true,
        fit_e: true,
    },
];

/// Central differences of the parametrised projection at the current values.
fn fd_jacobian(mp: &ModelParams, p: &Vector3<f64>) -> DMatrix<f64> {
    let x0 = mp.values();
    let mut j = DMatrix::zeros(2, x0.len());
    let mut work = mp.clone();
    for k in 0..x0.len() {
        let h = 1e-6 * x0[k].abs().max(1.0);
        let mut x = x0.clone();
        x[k] = x0[k] + h;
        work.set_values(&x).unwrap();
        let qp = work.model().project(p).unwrap();
        x[k] = x0[k] - h;
        work.set_values(&x).unwrap();
        let qm = work.model().project(p).unwrap();
        j.set_column(k, &((qp - qm) / (2.0 * h)));
    }
    j
}

fn check_jacobian(mp: &ModelParams, p: &Vector3<f64>, what: &str) {
    let (q, j) = mp.project_with_jacobian(p).unwrap();
    assert!((q - mp.model().project(p).unwrap()).norm() == 0.0);
    let fd = fd_jacobian(mp, p);
    let names = mp.names();
    for k in 0..j.ncols() {
        let scale = j.column(k).abs().max().max(fd.column(k).abs().max());
        for i in 0..2 {
            let err = (j[(i, k)] - fd[(i, k)]).abs();
            assert!(
                err <= 1e-6 * scale + 1e-6,
                "{what}: ∂q{i}/∂{} analytic {} vs FD {} (err {err})",
                names[k],
                j[(i, k)],
                fd[(i, k)]
            );
        }
    }
}

#[test]
fn reproduces_vector_cameras_exactly() {
    let all = vectors();
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let tol = if matches!(m.kind, ModelKind::Cahvore { .. }) {
            1e-8
        } else {
            1e-9
        };
        for spec in SPECS {
            let mp = ModelParams::new(&m, spec).unwrap();
            let pm = mp.model();
            assert_eq!(pm.r[0], 0.0);
            assert_eq!(pm.kind, m.kind);
            for rec in cam["projections"].as_array().unwrap() {
                let p = v3(&rec["P_world"]);
                let q = pm.project(&p).unwrap();
                let err = (q - v2(&rec["q"])).norm();
                assert!(err < tol, "{} {spec:?}: {err} px", cam["name"]);
                let (q2, _) = mp.project_with_jacobian(&p).unwrap();
                assert_eq!(q, q2);
            }
            // Round trip through the values.
            let mut mp2 = mp.clone();
            mp2.set_values(&mp.values()).unwrap();
            assert_eq!(mp2.model(), pm);
        }
    }
}

#[test]
fn parameter_counts_and_names() {
    let all = vectors();
    let cahvor = model_of(camera(&all, "cahvor_truth_left_raw_skewed"));
    let cahvore = model_of(camera(&all, "cahvore_fisheye_L0"));
    let cahv = CameraModel::cahv(cahvor.c, cahvor.a, cahvor.h, cahvor.v).unwrap();
    let full = SPECS[0];
    // The DOF counts of spec §8: 11, 15, 18.
    assert_eq!(ModelParams::new(&cahv, full).unwrap().len(), 11);
    assert_eq!(ModelParams::new(&cahvor, full).unwrap().len(), 15);
    assert_eq!(ModelParams::new(&cahvore, full).unwrap().len(), 18);
    let mp = ModelParams::new(&cahvore, SPECS[1]).unwrap();
    assert_eq!(
        mp.names(),
        [
            "rot_x", "rot_y", "rot_z", "c_x", "c_y", "c_z", "fx", "fy", "cx", "cy", "alpha",
            "beta", "r1", "r2"
        ]
    );
    assert_eq!(ModelParams::new(&cahvore, SPECS[4]).unwrap().len(), 6);
    assert_eq!(ModelParams::new(&cahvore, SPECS[2]).unwrap().len(), 11);
    // Values are the pinhole numbers of the model (exact_skew_pinhole of the vectors).
    let pin = &camera(&all, "cahvor_truth_left_raw_skewed")["exact_skew_pinhole"];
    let mp = ModelParams::new(&cahvor, full).unwrap();
    let x = mp.values();
    let names = mp.names();
    for (name, key) in [
        ("fx", "fx"),
        ("fy", "fy"),
        ("cx", "cx"),
        ("cy", "cy"),
        ("skew", "skew"),
        ("alpha", "alpha"),
        ("beta", "beta"),
    ] {
        let k = names.iter().position(|n| n == name).unwrap();
        assert!(
            (x[k] - f(&pin[key])).abs() < 1e-9,
            "{name}: {} vs {}",
            x[k],
            pin[key]
        );
    }
}

#[test]
fn set_values_refuses_bad_input() {
    let all = vectors();
    let m = model_of(camera(&all, "cahvore_perspective_L1"));
    let mut mp = ModelParams::new(&m, SPECS[1]).unwrap();
    let before = mp.model();
    let err = mp.set_values(&DVector::zeros(3)).unwrap_err();
    assert!(
        matches!(
            err,
            HipsError::ParamLength {
                expected: 14,
                got: 3
            }
        ),
        "{err}"
    );
    let mut x = mp.values();
    x[7] = f64::NAN;
    assert!(matches!(
        mp.set_values(&x),
        Err(HipsError::NotFinite { .. })
    ));
    assert_eq!(mp.model(), before);
}

#[test]
fn jacobian_matches_finite_differences_on_vector_cameras() {
    let all = vectors();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let mut mp = ModelParams::new(&m, SPECS[0]).unwrap();
        // Away from the reference too (the rotation's left Jacobian is then not I).
        let mut x = mp.values();
        for k in 0..3 {
            x[k] += rng.gen_range(-0.2..0.2);
        }
        let moved = mp.clone();
        mp.set_values(&x).unwrap();
        for rec in cam["jacobians"].as_array().unwrap() {
            let p = v3(&rec["P_world"]);
            check_jacobian(&moved, &p, cam["name"].as_str().unwrap());
            // The moved camera may not see the point; check where it does.
            if mp.model().project(&p).is_ok() {
                check_jacobian(&mp, &p, cam["name"].as_str().unwrap());
            }
        }
        // Points the moved camera sees.
        let mm = mp.model();
        for _ in 0..3 {
            let p = random_point(&mut rng, &mm, 0.5, 2.0 * cam_scale(cam));
            check_jacobian(&mp, &p, "moved");
        }
    }
}

fn cam_scale(cam: &serde_json::Value) -> f64 {
    if cam["units"].as_str().unwrap_or("m").starts_with("cm") {
        100.0
    } else {
        1.0
    }
}

#[test]
fn jacobian_matches_finite_differences_on_random_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for trial in 0..25 {
        let kind = trial % 5;
        let m = random_model(&mut rng, kind);
        let spec = SPECS[(trial as usize / 5) % SPECS.len()];
        let mut mp = ModelParams::new(&m, spec).unwrap();
        let mut x = mp.values();
        for k in 0..3 {
            x[k] += rng.gen_range(-0.1..0.1);
        }
        mp.set_values(&x).unwrap();
        let mm = mp.model();
        let mut checked = 0;
        for _ in 0..4 {
            let range = rng.gen_range(0.3..3.0);
            let p = random_point(&mut rng, &mm, 0.6, range);
            if mm.project(&p).is_ok() {
                check_jacobian(&mp, &p, &format!("trial {trial} kind {kind} {spec:?}"));
                checked += 1;
            }
        }
        assert!(checked >= 2, "trial {trial}: only {checked} points visible");
    }
}

#[test]
fn rebase_keeps_the_model() {
    let all = vectors();
    let m = model_of(camera(&all, "cahvor_truth_left_orthogonalized"));
    let mut mp = ModelParams::new(&m, SPECS[0]).unwrap();
    let mut x = mp.values();
    x[0] += 0.05;
    x[2] -= 0.03;
    mp.set_values(&x).unwrap();
    let before = mp.model();
    mp.rebase();
    assert_eq!(mp.values().rows(0, 3).norm(), 0.0);
    let after = mp.model();
    for rec in camera(&all, "cahvor_truth_left_orthogonalized")["projections"]
        .as_array()
        .unwrap()
    {
        let p = v3(&rec["P_world"]);
        if let Ok(q) = before.project(&p) {
            assert!((q - after.project(&p).unwrap()).norm() < 1e-9);
        }
    }
}

#[test]
fn full_parametrisation_has_no_gauge_freedom() {
    // Stacked, column-normalised Jacobian over many points has full column rank (spec §8:
    // the raw 18 numbers have two null directions; the minimal set has none).
    let all = vectors();
    for name in ["cahvor_truth_left_raw_skewed", "cahvore_fisheye_L0"] {
        let cam = camera(&all, name);
        let m = model_of(cam);
        let spec = ParamSpec {
            fit: FitSet::All,
            fit_skew: true,
            fit_e: false,
        };
        let mp = ModelParams::new(&m, spec).unwrap();
        let recs = cam["projections"].as_array().unwrap();
        let mut j = DMatrix::zeros(2 * recs.len(), mp.len());
        for (i, rec) in recs.iter().enumerate() {
            let (_, ji) = mp.project_with_jacobian(&v3(&rec["P_world"])).unwrap();
            j.rows_mut(2 * i, 2).copy_from(&ji);
        }
        for k in 0..j.ncols() {
            let n = j.column(k).norm();
            j.column_mut(k).unscale_mut(n);
        }
        let sv = j.singular_values();
        let ratio = sv.min() / sv.max();
        assert!(ratio > 1e-6, "{name}: conditioning {ratio}");
        // The raw JPL Jacobian has two null directions (rank 16 of 18).
        let mut raw = DMatrix::zeros(2 * recs.len(), m.jpl_param_count());
        for (i, rec) in recs.iter().enumerate() {
            let (_, _, ji) = m.project_with_param_jacobian(&v3(&rec["P_world"])).unwrap();
            raw.rows_mut(2 * i, 2).copy_from(&ji);
        }
        let sv = raw.singular_values();
        let mut s: Vec<f64> = sv.iter().copied().collect();
        s.sort_by(|a, b| b.partial_cmp(a).unwrap());
        let n = s.len();
        assert!(
            s[n - 2] / s[0] < 1e-9,
            "{name}: raw JPL Jacobian should have 2 null directions: {s:?}"
        );
        assert!(
            s[n - 3] / s[0] > 1e-9,
            "{name}: raw JPL rank too low: {s:?}"
        );
    }
}

#[test]
fn model_without_valid_field_is_refused() {
    let all = vectors();
    let mut m = model_of(camera(&all, "cahvor_truth_left_orthogonalized"));
    m.r[0] = -1.2;
    let err = ModelParams::new(&m, SPECS[0]).unwrap_err();
    assert!(matches!(err, HipsError::InvalidModel { .. }), "{err}");
}

#[test]
fn extrinsics_fit_moves_only_the_pose() {
    let all = vectors();
    let m = model_of(camera(&all, "cahvore_perspective_L1"));
    let mut mp = ModelParams::new(&m, SPECS[4]).unwrap();
    let mut x = mp.values();
    x[1] += 0.1;
    x[4] += 0.2;
    mp.set_values(&x).unwrap();
    let moved = mp.model();
    let (a, b) = (m.without_r0().internal(), moved.internal());
    assert!((a.hs - b.hs).abs() < 1e-9 && (a.vc - b.vc).abs() < 1e-9);
    assert!((a.theta - b.theta).abs() < 1e-12);
    assert!((moved.c - m.c - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-15);
    let g = m.without_r0();
    assert!((moved.o.dot(&moved.a) - g.o.dot(&g.a)).abs() < 1e-12);
    assert_eq!(moved.r, m.without_r0().r);
    assert_eq!(moved.e, m.e);
}
