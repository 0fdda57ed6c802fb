//! Internal parameters, exact pinhole ⇄ CAHV, mrcal form and the r0 gauge map against the
//! shared vectors (spec §2.3, §2.4, §5, §8).

mod common;

use common::*;
use hips::camera::{CameraModel, ModelKind, MrcalModel, Pinhole};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn m3(v: &serde_json::Value) -> Matrix3<f64> {
    let m = mat(v);
    Matrix3::from_fn(|i, j| m[(i, j)])
}

#[test]
fn internal_parameters_match_vectors() {
    let all = vectors();
    for cam in all["cameras"].as_array().unwrap() {
        let m = model_of(cam);
        let want = &cam["internal"];
        let got = m.internal();
        let name = cam["name"].as_str().unwrap();
        for (g, key) in [
            (got.hs, "hs"),
            (got.hc, "hc"),
            (got.vs, "vs"),
            (got.vc, "vc"),
        ] {
            let w = f(&want[key]);
            assert!((g - w).abs() < 1e-9 * w.abs(), "{name} {key}: {g} vs {w}");
        }
        let w = f(&want["theta"]);
        assert!(
            (got.theta - w).abs() < 1e-12,
            "{name} theta: {} vs {w}",
            got.theta
        );
    }
}

#[test]
fn exact_skew_pinhole_matches_vectors() {
    let all = vectors();
    let cam = camera(&all, "cahvor_truth_left_raw_skewed");
    let m = model_of(cam);
    let want = &cam["exact_skew_pinhole"];
    let pin = Pinhole::from_model(&m).unwrap();
    for (g, key) in [
        (pin.fx, "fx"),
        (pin.fy, "fy"),
        (pin.cx, "cx"),
        (pin.cy, "cy"),
        (pin.skew, "skew"),
    ] {
        let w = f(&want[key]);
        assert!((g - w).abs() < 1e-9 * w.abs().max(1.0), "{key}: {g} vs {w}");
    }
    let r = pin.camera_from_world.rotation.to_rotation_matrix();
    assert!((r.matrix() - m3(&want["R_cam_world"])).abs().max() < 1e-12);
    assert!((pin.camera_from_world.translation.vector - v3(&want["t_cam_world"])).norm() < 1e-10);
    let o_cam = r * m.o;
    assert!((o_cam - v3(&want["o_cam"])).norm() < 1e-12);
    // Back to CAHV: the same linear core.
    let back = pin.to_cahv().unwrap();
    assert!((back.c - m.c).norm() < 1e-10);
    assert!((back.a - m.a).norm() < 1e-14);
    assert!((back.h - m.h).norm() < 1e-10);
    assert!((back.v - m.v).norm() < 1e-10);
}

#[test]
fn pinhole_projection_equals_cahv_on_random_models() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let m = random_model(&mut rng, 0);
        let pin = Pinhole::from_model(&m).unwrap();
        let back = pin.to_cahv().unwrap();
        for _ in 0..5 {
            let p = random_point(&mut rng, &m, 0.7, 2.0);
            let q = m.project(&p).unwrap();
            assert!((pin.project(&p) - q).norm() < 1e-9);
            assert!((back.project(&p).unwrap() - q).norm() < 1e-9);
        }
    }
}

#[test]
fn mirrored_model_is_refused() {
    let all = vectors();
    let m = model_of(camera(&all, "cahvor_truth_left_orthogonalized"));
    let mirrored = CameraModel::cahv(m.c, m.a, -m.h + 2.0 * m.h.dot(&m.a) * m.a, m.v).unwrap();
    assert!(Pinhole::from_model(&mirrored).is_err());
    assert!(mirrored.to_mrcal().is_err());
}

#[test]
fn mrcal_form_matches_vectors() {
    let all = vectors();
    for cam in all["cameras"].as_array().unwrap() {
        let Some(mr) = cam.get("mrcal") else { continue };
        let name = cam["name"].as_str().unwrap();
        let m = model_of(cam);
        let (got, skew) = m.to_mrcal().unwrap();
        assert!(skew.abs() < 1e-12, "{name}: skew {skew}");
        let want: Vec<f64> = mr["intrinsics"].as_array().unwrap().iter().map(f).collect();
        assert_eq!(got.intrinsics.len(), want.len());
        for (k, (g, w)) in got.intrinsics.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() < 1e-9 * w.abs().max(1.0),
                "{name} intrinsic {k}: {g} vs {w}"
            );
        }
        assert!((got.ref_from_cam - m3(&mr["R_ref_cam"])).abs().max() < 1e-12);
        assert!((got.t_ref_cam - v3(&mr["t_ref_cam"])).norm() < 1e-12);
        // And back: the same pixels.
        let back = got.to_model().unwrap();
        for rec in cam["projections"].as_array().unwrap() {
            let p = v3(&rec["P_world"]);
            assert!((back.project(&p).unwrap() - m.project(&p).unwrap()).norm() < 1e-9);
        }
    }
}

#[test]
fn mrcal_import_of_skewed_model_orthogonalises_like_mrcal() {
    let all = vectors();
    let raw = camera(&all, "cahvor_truth_left_raw_skewed");
    let ortho = model_of(camera(&all, "cahvor_truth_left_orthogonalized"));
    let m = model_of(raw);
    let (mr, skew) = m.to_mrcal().unwrap();
    let want_skew = f(&raw["internal"]["theta"]) + std::f64::consts::FRAC_PI_2;
    assert!((skew - want_skew).abs() < 1e-12);
    assert!(skew.to_degrees() > 0.35);
    let back = mr.to_model().unwrap();
    assert!(
        (back.v - ortho.v).norm() < 1e-9,
        "{} vs {}",
        back.v,
        ortho.v
    );
    for rec in raw["projections"].as_array().unwrap() {
        let p = v3(&rec["P_world"]);
        let q = back.project(&p).unwrap();
        assert!((q - v2(&rec["q_if_orthogonalized"])).norm() < 1e-9);
    }
}

#[test]
fn mrcal_testsuite_cahvore_regression() {
    let all = vectors();
    let cases = all["special_cases"]["mrcal_testsuite_cahvore_regression"]["cases"]
        .as_array()
        .unwrap();
    for case in cases {
        let lens = case["lensmodel"].as_str().unwrap();
        let l: f64 = lens.rsplit('=').next().unwrap().parse().unwrap();
        let mr = MrcalModel {
            kind: ModelKind::Cahvore { linearity: l },
            intrinsics: case["intrinsics"]
                .as_array()
                .unwrap()
                .iter()
                .map(f)
                .collect(),
            ref_from_cam: Matrix3::identity(),
            t_ref_cam: Vector3::zeros(),
        };
        let m = mr.to_model().unwrap();
        for (p, q) in case["p_cam"]
            .as_array()
            .unwrap()
            .iter()
            .zip(case["q_ref_impl"].as_array().unwrap())
        {
            let got = m.project(&v3(p)).unwrap();
            assert!((got - v2(q)).norm() < 1e-8, "{lens}: {got} vs {q}");
        }
    }
}

#[test]
fn fisheye_unprojection_beyond_90_degrees_is_not_mirrored() {
    let all = vectors();
    let cam = camera(&all, "cahvore_fisheye_L0");
    let mut k: Vec<f64> = cam["mrcal"]["intrinsics"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    k[9] = 0.0;
    k[10] = 0.0;
    k[11] = 0.0;
    let m = MrcalModel {
        kind: ModelKind::Cahvore { linearity: 0.0 },
        intrinsics: k,
        ref_from_cam: Matrix3::identity(),
        t_ref_cam: Vector3::zeros(),
    }
    .to_model()
    .unwrap();
    let cases = all["special_cases"]["mrcal_unproject_behind_flip_pitfall"]["cases"]
        .as_array()
        .unwrap();
    let mut behind = 0;
    for case in cases {
        let q = v2(&case["q"]);
        let ray = m.unproject(&q).unwrap();
        let want = v3(&case["v_correct"]).normalize();
        assert!(
            (ray.direction - want).norm() < 1e-10,
            "{q}: {} vs {want}",
            ray.direction
        );
        assert!((m.project(&(ray.origin + 3.0 * ray.direction)).unwrap() - q).norm() < 1e-8);
        if ray.direction.z < 0.0 {
            behind += 1;
        }
    }
    assert_eq!(behind, 2);
}

#[test]
fn r0_gauge_transform_matches_vectors() {
    let all = vectors();
    let mut n = 0;
    for case in all["special_cases"]["r0_gauge_transform"]["cases"]
        .as_array()
        .unwrap()
    {
        let name = case["camera"].as_str().unwrap();
        let Some(cam) = all["cameras"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
        else {
            continue; // a camera of the unshipped acceptance set
        };
        let m = model_of(cam);
        assert!((m.r - v3(&case["original"]["R"])).norm() < 1e-15);
        let g = m.without_r0();
        let t = &case["transformed"];
        assert!((g.a - v3(&t["A"])).norm() < 1e-12);
        assert!((g.h - v3(&t["H"])).norm() < 1e-9);
        assert!((g.v - v3(&t["V"])).norm() < 1e-9);
        assert!((g.r - v3(&t["R"])).norm() < 1e-14);
        assert_eq!(g.o, m.o);
        assert_eq!(g.e, m.e);
        let ti = &case["transformed_internal"];
        let gi = g.internal();
        assert!((gi.hs - f(&ti["hs"])).abs() < 1e-9);
        assert!((gi.theta.to_degrees() - f(&ti["theta_deg"])).abs() < 1e-9);
        let tol = if matches!(m.kind, ModelKind::Cahvore { .. }) {
            1e-8
        } else {
            1e-9
        };
        for rec in cam["projections"].as_array().unwrap() {
            let p = v3(&rec["P_world"]);
            assert!((g.project(&p).unwrap() - m.project(&p).unwrap()).norm() < tol);
        }
        for rec in cam["unprojections"].as_array().unwrap() {
            let q = v2(&rec["q"]);
            let (a, b) = (m.unproject(&q).unwrap(), g.unproject(&q).unwrap());
            assert!((a.direction - b.direction).norm() < 1e-10);
            assert!((a.origin - b.origin).norm() < 1e-12);
        }
        n += 1;
    }
    assert_eq!(n, 2);
}
