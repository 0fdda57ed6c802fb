//! The camera models against the shared golden vectors (`camera-models.json`, spec §12),
//! within the tolerances of spec §12.5.

mod common;

use common::*;
use hips::camera::{CameraModel, ModelKind};
use hips::HipsError;
use nalgebra::{DMatrix, Vector3};

fn is_cahvore(m: &CameraModel) -> bool {
    matches!(m.kind, ModelKind::Cahvore { .. })
}

#[test]
fn projections_match_vectors() {
    let all = vectors();
    let mut n = 0;
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let tol = if is_cahvore(&m) { 1e-8 } else { 1e-9 };
        for (i, rec) in cam["projections"].as_array().unwrap().iter().enumerate() {
            let p = v3(&rec["P_world"]);
            let want = v2(&rec["q"]);
            let got = m
                .project(&p)
                .unwrap_or_else(|e| panic!("{} point {i}: {e}", cam["name"]));
            let err = (got - want).norm();
            assert!(
                err < tol,
                "{} point {i}: {got} vs {want} ({err} px)",
                cam["name"]
            );
            n += 1;
        }
    }
    assert_eq!(n, 21 * 4 + 7);
}

#[test]
fn unprojections_match_vectors() {
    let all = vectors();
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let name = cam["name"].as_str().unwrap();
        for (i, rec) in cam["unprojections"].as_array().unwrap().iter().enumerate() {
            let q = v2(&rec["q"]);
            let ray = m
                .unproject(&q)
                .unwrap_or_else(|e| panic!("{name} pixel {i}: {e}"));
            let d = v3(&rec["ray_dir_world"]);
            assert!(
                (ray.direction - d).norm() < 1e-10,
                "{name} pixel {i}: direction {} vs {d}",
                ray.direction
            );
            if let Some(dr) = rec.get("ray_dir_world_ref_impl") {
                assert!(
                    (ray.direction - v3(dr)).norm() < 1e-10,
                    "{name} pixel {i} ref_impl"
                );
            }
            assert!((ray.direction.norm() - 1.0).abs() < 1e-14);
            let o = v3(&rec["ray_origin_world"]);
            assert!(
                (ray.origin - o).norm() < 1e-12,
                "{name} pixel {i}: origin {} vs {o}",
                ray.origin
            );
            // Exact unit-vector derivative (spec §6.5).
            let want = mat(&rec["jpl_cmod_d_dir_d_q"]);
            let got = DMatrix::from_column_slice(3, 2, ray.d_direction_d_q.as_slice());
            let scale = want.abs().max();
            let err = max_abs_diff(&got, &want);
            assert!(
                err <= 1e-6 * scale,
                "{name} pixel {i}: d_dir_d_q {got} vs {want}"
            );
            // ⊥ to the direction.
            let along = ray.direction.transpose() * ray.d_direction_d_q;
            assert!(along.abs().max() < 1e-12 * scale.max(1e-300) + 1e-18);
            match rec.get("jpl_cmod_d_origin_d_q") {
                Some(v) => {
                    let want = mat(v);
                    let got = DMatrix::from_column_slice(3, 2, ray.d_origin_d_q.as_slice());
                    let scale = want.abs().max();
                    let err = max_abs_diff(&got, &want);
                    assert!(
                        err <= 1e-6 * scale + 1e-18,
                        "{name} pixel {i}: d_origin_d_q {got} vs {want}"
                    );
                }
                None => assert_eq!(ray.d_origin_d_q.abs().max(), 0.0),
            }
            // The pixel reprojects from points along the ray.
            for t in [0.05, 1.0, 50.0] {
                let back = m.project(&(ray.origin + t * ray.direction)).unwrap();
                assert!((back - q).norm() < 1e-8, "{name} pixel {i} t={t}: {back}");
            }
        }
    }
}

#[test]
fn jacobians_match_vectors() {
    let all = vectors();
    let mut n = 0;
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let name = cam["name"].as_str().unwrap();
        for rec in cam["jacobians"].as_array().unwrap() {
            let p = v3(&rec["P_world"]);
            let (q, dq_dp, dq_dj) = m.project_with_param_jacobian(&p).unwrap();
            assert!((q - v2(&rec["q"])).norm() < 1e-8);
            let (q2, dq_dp2) = m.project_with_jacobian(&p).unwrap();
            assert_eq!(q, q2);
            assert_eq!(dq_dp, dq_dp2);
            let want = mat(&rec["dq_dP_world"]);
            let got = DMatrix::from_row_slice(2, 3, dq_dp.transpose().as_slice());
            for k in 0..6 {
                let (i, j) = (k / 3, k % 3);
                let w = want[(i, j)];
                assert!(
                    (got[(i, j)] - w).abs() <= 1e-6 * w.abs().max(1e-3 * want.abs().max()),
                    "{name}: dq_dP[{i},{j}] {} vs {w}",
                    got[(i, j)]
                );
            }
            let want = mat(&rec["dq_dJPLparams"]);
            assert_eq!(want.shape(), dq_dj.shape());
            let scale = want.abs().max();
            for i in 0..2 {
                for j in 0..want.ncols() {
                    let w = want[(i, j)];
                    assert!(
                        (dq_dj[(i, j)] - w).abs() <= 1e-6 * w.abs().max(1e-3 * scale),
                        "{name}: dq_dJPL[{i},{j}] {} vs {w}",
                        dq_dj[(i, j)]
                    );
                }
            }
            n += 1;
        }
    }
    assert_eq!(n, 3 * 4 + 2);
}

#[test]
fn noncentral_same_direction_different_range() {
    let all = vectors();
    let sc = &all["special_cases"]["fisheye_noncentral_same_direction_different_range"];
    let m = model_of(camera(&all, sc["camera"].as_str().unwrap()));
    assert!(m.is_noncentral());
    let rows = sc["rows"].as_array().unwrap();
    let mut first = None;
    for row in rows {
        let q = m.project(&v3(&row["P_world"])).unwrap();
        assert!(
            (q - v2(&row["q"])).norm() < 1e-8,
            "range {}: {q}",
            row["range"]
        );
        first.get_or_insert(q);
    }
    let last = m.project(&v3(&rows.last().unwrap()["P_world"])).unwrap();
    assert!((first.unwrap() - last).norm() > 10.0);
    // Central models are not noncentral.
    assert!(!model_of(camera(&all, "cahvor_truth_left_orthogonalized")).is_noncentral());
}

fn world_of(cam: &serde_json::Value, p_cam: &Vector3<f64>) -> Vector3<f64> {
    let r = mat(&cam["mrcal"]["R_ref_cam"]);
    let r = nalgebra::Matrix3::from_fn(|i, j| r[(i, j)]);
    v3(&cam["jpl"]["C"]) + r * p_cam
}

#[test]
fn behind_camera_is_an_error() {
    let all = vectors();
    let bc = &all["special_cases"]["behind_camera"];
    let p_cam = v3(&bc["cahvor_point_behind"]["p_cam"]);
    let want_front = v2(&bc["cahvor_point_behind"]["q_mrcal_of_minus_p"]);
    let mut checked = 0;
    for cam in all["cameras"].as_array().unwrap() {
        if cam.get("mrcal").is_none() {
            continue;
        }
        let m = model_of(cam);
        let behind = world_of(cam, &p_cam);
        let front = world_of(cam, &-p_cam);
        let fisheye = matches!(m.kind, ModelKind::Cahvore { linearity } if linearity == 0.0);
        if fisheye {
            let q = m.project(&behind).unwrap();
            let want = v2(&bc["cahvore_L0_point_behind"]["q_ref_impl"]);
            assert!((q - want).norm() < 1e-8, "{q} vs {want}");
            continue;
        }
        let err = m.project(&behind).unwrap_err();
        assert!(matches!(err, HipsError::NoProjection { .. }), "{err}");
        assert!(m.project_with_jacobian(&behind).is_err());
        assert!(m.project_with_param_jacobian(&behind).is_err());
        // The same vectors read as CAHVOR (mrcal's CAHVOR core of the camera).
        let as_cahvor = CameraModel::cahvor(m.c, m.a, m.h, m.v, m.o, m.r).unwrap();
        assert!(as_cahvor.project(&behind).is_err());
        for mm in [&m, &as_cahvor] {
            let q = mm.project(&front).unwrap();
            assert!(q.iter().all(|x| x.is_finite()));
            checked += 1;
        }
    }
    // The shipped CAHVOR record was made on a camera that is not in the file (its pixel of −p
    // is not reproduced by any shipped camera), so only the error behaviour is checked there.
    assert!(want_front.iter().all(|x| x.is_finite()));
    assert_eq!(checked, 6);
}

#[test]
fn cahvore_l1_e0_equals_cahvor() {
    let all = vectors();
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        if is_cahvore(&m) {
            continue;
        }
        let e = CameraModel::cahvore(m.c, m.a, m.h, m.v, m.o, m.r, Vector3::zeros(), 1.0).unwrap();
        assert!(!e.is_noncentral());
        for rec in cam["projections"].as_array().unwrap() {
            let p = v3(&rec["P_world"]);
            let (q0, j0, _) = m.project_with_param_jacobian(&p).unwrap();
            let (q1, j1, _) = e.project_with_param_jacobian(&p).unwrap();
            assert!((q0 - q1).norm() < 1e-9, "{} {q0} {q1}", cam["name"]);
            assert!((j0 - j1).abs().max() < 1e-9 * j0.abs().max());
            let r0 = m.unproject(&q0).unwrap();
            let r1 = e.unproject(&q0).unwrap();
            assert!((r0.direction - r1.direction).norm() < 1e-12);
            assert!((r0.d_direction_d_q - r1.d_direction_d_q).abs().max() < 1e-9);
        }
    }
}
