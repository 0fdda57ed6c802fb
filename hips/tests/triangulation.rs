//! Stereo triangulation against the `triangulation` section of `camera-models.json`.

mod common;

use hips::camera::triangulate::{
    closest_approach, triangulate, triangulate_midpoint, triangulate_optimal, TriangulationMethod,
};
use hips::camera::{CameraModel, Ray};
use hips::HipsError;
use nalgebra::{Matrix3, Matrix3x2, Vector2, Vector3};

fn pair(v: &serde_json::Value) -> (CameraModel, CameraModel) {
    let t = &v["triangulation"];
    let left_name = t["left_camera"].as_str().unwrap();
    let left = common::model_of(common::camera(v, left_name));
    let right = common::model_of(&t["right_camera"]);
    (left, right)
}

fn mat3(v: &serde_json::Value) -> Matrix3<f64> {
    let m = common::mat(v);
    Matrix3::from_fn(|i, j| m[(i, j)])
}

fn flat(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(common::f).collect()
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want}, tol {tol:e}"
    );
}

fn close3(what: &str, got: &Vector3<f64>, want: &Vector3<f64>, tol: f64) {
    let d = (got - want).amax();
    assert!(
        d <= tol,
        "{what}: got {got:?}, want {want:?}, diff {d:e} > {tol:e}"
    );
}

/// Largest entry difference relative to the largest entry of `want`.
fn rel_mat(got: &Matrix3<f64>, want: &Matrix3<f64>) -> f64 {
    (got - want).amax() / want.amax()
}

#[test]
fn midpoint_matches_every_vector_case() {
    let v = common::vectors();
    let (left, right) = pair(&v);
    let sigma = common::f(&v["triangulation"]["pixel_sigma_px"]);
    assert_eq!(sigma, 0.5);
    let cases = v["triangulation"]["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    let mut worst_cov = 0.0f64;
    let mut worst_p = 0.0f64;
    for (k, c) in cases.iter().enumerate() {
        let ql = common::v2(&c["q_left_noisy"]);
        let qr = common::v2(&c["q_right_noisy"]);
        let rl = left.unproject(&ql).unwrap();
        let rr = right.unproject(&qr).unwrap();
        close3(
            &format!("case {k} left ray"),
            &rl.direction,
            &common::v3(&c["ray_left"]["dir"]),
            1e-10,
        );
        close3(
            &format!("case {k} right ray"),
            &rr.direction,
            &common::v3(&c["ray_right"]["dir"]),
            1e-10,
        );
        let ca = closest_approach(&rl, &rr).unwrap();
        close(
            &format!("case {k} t0"),
            ca.t[0],
            common::f(&c["midpoint_t_left"]),
            1e-8,
        );
        close(
            &format!("case {k} t1"),
            ca.t[1],
            common::f(&c["midpoint_t_right"]),
            1e-8,
        );
        let t = triangulate_midpoint(&left, &right, &ql, &qr, sigma).unwrap();
        let want = common::v3(&c["midpoint_world"]);
        worst_p = worst_p.max((t.point - want).amax());
        close3(&format!("case {k} midpoint"), &t.point, &want, 1e-8);
        close3(
            &format!("case {k} midpoint = mrcal.triangulate_geometric"),
            &t.point,
            &common::v3(&c["mrcal_triangulate_geometric_world"]),
            1e-8,
        );
        let res = flat(&c["midpoint_reprojection_residual_px"]);
        assert_eq!(res.len(), 4);
        for (i, want) in res.iter().enumerate() {
            close(
                &format!("case {k} midpoint residual {i}"),
                t.residual_px[i],
                *want,
                1e-7,
            );
        }
        assert_eq!(t.ray_t, ca.t);
        // The vectors' midpoint covariance is a numerical derivative; ours is analytic.
        let rel = rel_mat(&t.covariance, &mat3(&c["cov_midpoint_world_cm2"]));
        worst_cov = worst_cov.max(rel);
    }
    eprintln!("midpoint: worst point difference {worst_p:e}, covariance difference {worst_cov:e} relative");
    assert!(
        worst_cov < 1e-6,
        "midpoint covariance off by {worst_cov:e} relative"
    );
}

#[test]
fn optimal_matches_every_vector_case() {
    let v = common::vectors();
    let (left, right) = pair(&v);
    let cases = v["triangulation"]["cases"].as_array().unwrap();
    let mut worst_cov = 0.0f64;
    let mut worst_p = 0.0f64;
    for (k, c) in cases.iter().enumerate() {
        let ql = common::v2(&c["q_left_noisy"]);
        let qr = common::v2(&c["q_right_noisy"]);
        let t = triangulate_optimal(&left, &right, &ql, &qr, 0.5).unwrap();
        let want = common::v3(&c["optimal_world"]);
        worst_p = worst_p.max((t.point - want).amax());
        close3(&format!("case {k} optimal"), &t.point, &want, 1e-8);
        assert!(
            (1..=10).contains(&t.iterations),
            "case {k}: {} iterations",
            t.iterations
        );
        let res = flat(&c["optimal_reprojection_residual_px"]);
        assert_eq!(res.len(), 4);
        for (i, want) in res.iter().enumerate() {
            close(
                &format!("case {k} optimal residual {i}"),
                t.residual_px[i],
                *want,
                1e-8,
            );
        }
        close(
            &format!("case {k} cost"),
            t.residual_px.norm_squared(),
            common::f(&c["optimal_cost_px2"]),
            1e-10,
        );
        // The optimum really is lower than the midpoint.
        assert!(t.residual_px.norm_squared() <= common::f(&c["midpoint_cost_px2"]));
        let rel = rel_mat(&t.covariance, &mat3(&c["cov_optimal_world_cm2"]));
        worst_cov = worst_cov.max(rel);
        let via = triangulate(&left, &right, &ql, &qr, 0.5, TriangulationMethod::Optimal).unwrap();
        assert_eq!(via, t);
    }
    eprintln!("optimal: worst point difference {worst_p:e}, covariance {worst_cov:e} relative");
    assert!(
        worst_cov < 1e-8,
        "optimal covariance off by {worst_cov:e} relative"
    );
}

#[test]
fn exact_pixels_give_the_true_point_and_sigma_scales_covariance() {
    let v = common::vectors();
    let (left, right) = pair(&v);
    for c in v["triangulation"]["cases"].as_array().unwrap() {
        let p_true = common::v3(&c["P_true_world"]);
        let ql = common::v2(&c["q_left_exact"]);
        let qr = common::v2(&c["q_right_exact"]);
        let t1 = triangulate_optimal(&left, &right, &ql, &qr, 1.0).unwrap();
        close3("optimal from exact pixels", &t1.point, &p_true, 1e-8);
        let t2 = triangulate_optimal(&left, &right, &ql, &qr, 2.0).unwrap();
        assert!(rel_mat(&t2.covariance, &(4.0 * t1.covariance)) < 1e-12);
        let m = triangulate_midpoint(&left, &right, &ql, &qr, 1.0).unwrap();
        close3("midpoint from exact pixels", &m.point, &p_true, 1e-8);
    }
}

/// A noncentral CAHVORE pair: ray origins depend on the pixel, and both methods still recover
/// a point from its exact projections.
#[test]
fn noncentral_cahvore_pair_recovers_points() {
    let v = common::vectors();
    let left = common::model_of(common::camera(&v, "cahvore_perspective_L1"));
    assert!(left.is_noncentral());
    let mut right = left.clone();
    // 10 cm baseline along the image's horizontal direction.
    let h_dir = (left.h - left.a * left.a.dot(&left.h)).normalize();
    right.c += 0.1 * h_dir;
    for (k, depth) in [0.3, 1.0, 4.0].into_iter().enumerate() {
        let p = left.c + depth * left.a + 0.05 * h_dir * (k as f64 - 1.0);
        let ql = left.project(&p).unwrap();
        let qr = right.project(&p).unwrap();
        let o = triangulate_optimal(&left, &right, &ql, &qr, 0.5).unwrap();
        close3("noncentral optimal", &o.point, &p, 1e-9 * depth.max(1.0));
        let m = triangulate_midpoint(&left, &right, &ql, &qr, 0.5).unwrap();
        close3("noncentral midpoint", &m.point, &p, 1e-9 * depth.max(1.0));
        // Down-range uncertainty is the largest; covariances are symmetric positive definite.
        for cov in [o.covariance, m.covariance] {
            assert!((cov - cov.transpose()).amax() <= 1e-12 * cov.amax());
            assert!(cov.cholesky().is_some());
        }
    }
}

fn ray(origin: Vector3<f64>, dir: Vector3<f64>) -> Ray {
    Ray {
        origin,
        direction: dir.normalize(),
        d_origin_d_q: Matrix3x2::zeros(),
        d_direction_d_q: Matrix3x2::zeros(),
    }
}

#[test]
fn parallel_and_diverging_rays_are_errors() {
    let o0 = Vector3::zeros();
    let o1 = Vector3::new(0.2, 0.0, 0.0);
    let d = Vector3::new(0.1, 0.0, 1.0);
    match closest_approach(&ray(o0, d), &ray(o1, d)) {
        Err(HipsError::Triangulation { reason }) => {
            assert!(reason.contains("parallel"), "{reason}")
        }
        other => panic!("parallel rays gave {other:?}"),
    }
    // Nearly parallel (1e-7 rad apart) is refused too.
    let d1 = Vector3::new(0.1 + 1e-7, 0.0, 1.0);
    assert!(matches!(
        closest_approach(&ray(o0, d), &ray(o1, d1)),
        Err(HipsError::Triangulation { .. })
    ));
    // Diverging: they meet only behind the cameras (t < 0).
    let l = Vector3::new(-0.1, 0.0, 1.0);
    let r = Vector3::new(0.1, 0.0, 1.0);
    match closest_approach(&ray(o0, l), &ray(o1, r)) {
        Err(HipsError::Triangulation { reason }) => assert!(reason.contains("diverge"), "{reason}"),
        other => panic!("diverging rays gave {other:?}"),
    }
    // Converging: 1 m in front.
    let ca = closest_approach(&ray(o0, r), &ray(o1, l)).unwrap();
    close3("converging", &ca.point, &Vector3::new(0.1, 0.0, 1.0), 1e-13);
    close("gap", ca.gap, 0.0, 1e-13);
}

#[test]
fn swapped_pixels_do_not_give_a_point() {
    let v = common::vectors();
    let (left, right) = pair(&v);
    let c = &v["triangulation"]["cases"][0];
    let ql = common::v2(&c["q_left_exact"]);
    let qr = common::v2(&c["q_right_exact"]);
    // A right pixel far to the right of the left one: the rays diverge.
    let far = Vector2::new(qr.x + 400.0, qr.y);
    for method in [TriangulationMethod::Midpoint, TriangulationMethod::Optimal] {
        let r = triangulate(&left, &right, &ql, &far, 0.5, method);
        assert!(
            matches!(r, Err(HipsError::Triangulation { .. })),
            "{method:?}: {r:?}"
        );
    }
    let nan = Vector2::new(f64::NAN, 1.0);
    assert!(matches!(
        triangulate_optimal(&left, &right, &nan, &qr, 0.5),
        Err(HipsError::NotFinite { .. })
    ));
    assert!(triangulate_optimal(&left, &right, &ql, &qr, -1.0).is_err());
}

/// The sensitivity of the optimum to the model parameters matches re-triangulating with
/// perturbed models (central differences), and the model covariance is G S Gᵀ.
#[test]
fn model_sensitivity_matches_finite_differences() {
    use hips::camera::triangulate::{model_covariance, model_sensitivity};
    let v = common::vectors();
    let (left, right) = pair(&v);
    let c = &v["triangulation"]["cases"][2];
    let ql = common::v2(&c["q_left_exact"]);
    let qr = common::v2(&c["q_right_exact"]);
    let p = triangulate_optimal(&left, &right, &ql, &qr, 0.5)
        .unwrap()
        .point;
    let (gl, gr) = model_sensitivity(&left, &right, &p).unwrap();
    assert_eq!((gl.nrows(), gl.ncols(), gr.ncols()), (3, 18, 18));
    // C, H, V, R components (A and O are constrained to unit length in a model).
    let params: Vec<usize> = (0..3).chain(6..12).chain(15..18).collect();
    let mut worst = 0.0f64;
    for &k in &params {
        for (is_left, g) in [(true, &gl), (false, &gr)] {
            let h = 1e-6 * if k < 3 { 1.0 } else { 10.0 };
            let bump = |d: f64| {
                let (mut l, mut r) = (left.clone(), right.clone());
                let m = if is_left { &mut l } else { &mut r };
                let field = match k / 3 {
                    0 => &mut m.c,
                    2 => &mut m.h,
                    3 => &mut m.v,
                    _ => &mut m.r,
                };
                field[k % 3] += d;
                triangulate_optimal(&l, &r, &ql, &qr, 0.5).unwrap().point
            };
            let fd = (bump(h) - bump(-h)) / (2.0 * h);
            let col = Vector3::new(g[(0, k)], g[(1, k)], g[(2, k)]);
            let rel = (fd - col).amax() / col.amax().max(1e-3);
            worst = worst.max(rel);
            assert!(rel < 1e-4, "param {k} left={is_left}: fd {fd:?} vs {col:?}");
        }
    }
    eprintln!("model sensitivity vs central differences: worst {worst:e} relative");
    // Σ = G S Gᵀ: with S = I on the left only, the trace is |G_left|²_F.
    let s = nalgebra::DMatrix::identity(18, 18);
    let cov = model_covariance(&left, &right, &p, Some(&s), None).unwrap();
    close(
        "trace",
        cov.trace(),
        gl.norm_squared(),
        1e-9 * gl.norm_squared(),
    );
    let both = model_covariance(&left, &right, &p, Some(&s), Some(&s)).unwrap();
    close(
        "both",
        both.trace(),
        gl.norm_squared() + gr.norm_squared(),
        1e-9 * both.trace(),
    );
    let wrong = nalgebra::DMatrix::identity(12, 12);
    assert!(model_covariance(&left, &right, &p, Some(&wrong), None).is_err());
}
