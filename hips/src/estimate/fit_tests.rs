//! Tests of the static and on-line fits on synthetic data made with the camera models.

use nalgebra::{Vector2, Vector3};

use crate::camera::{FitSet, ModelParams};
use crate::error::HipsError;
use crate::estimate::problem::{optimum_stats, solve, LmSettings, ParamModel};
use crate::estimate::{
    static_fit, FitOptions, OnlineEstimator, OutlierRejection, RobustLoss, Sample, WeightPolicy,
};
use crate::testutil::*;

#[test]
fn recovers_a_known_model_from_noise_free_data_started_perturbed() {
    let truth = left_truth();
    let pts = workspace_points(40, 1);
    let s = samples(&truth, &pts, 0.0, 0);
    let fit = static_fit(&s, Some(&perturbed(&truth)), &FitOptions::default()).unwrap();
    assert!(fit.rms_px < 1e-7, "rms {}", fit.rms_px);
    let check = workspace_points(30, 99);
    let d = max_pixel_difference(&fit.model, &truth, &check);
    assert!(d < 1e-6, "max pixel difference {d}");
    assert!(fit.condition_number.is_finite() && fit.condition_number > 1.0);
    assert_eq!(fit.residuals_px.len(), 40);
    assert!(fit.rejected.is_empty());
}

#[test]
fn fits_from_the_dlt_without_a_nominal_model() {
    let truth = left_truth();
    let pts = workspace_points(40, 2);
    let s = samples(&truth, &pts, 0.0, 0);
    let fit = static_fit(&s, None, &FitOptions::default()).unwrap();
    assert!(fit.rms_px < 1e-6, "rms {}", fit.rms_px);
    let d = max_pixel_difference(&fit.model, &truth, &workspace_points(30, 98));
    assert!(d < 1e-5, "max pixel difference {d}");
}

#[test]
fn sample_order_does_not_change_the_result() {
    let truth = left_truth();
    let pts = workspace_points(40, 3);
    let s = samples(&truth, &pts, 0.5, 7);
    let mut rev = s.clone();
    rev.reverse();
    rev.swap(3, 17);
    let o = FitOptions::default();
    let a = static_fit(&s, Some(&truth), &o).unwrap();
    let b = static_fit(&rev, Some(&truth), &o).unwrap();
    let d = max_pixel_difference(&a.model, &b.model, &workspace_points(20, 5));
    assert!(d < 1e-9, "{d}");
    // Residuals follow the samples they belong to.
    let ra = a.residuals_px[0].unwrap();
    let rb = b.residuals_px[39].unwrap();
    assert!((ra - rb).norm() < 1e-9);
}

#[test]
fn noisy_fit_is_within_its_predicted_covariance() {
    // Coverage over 50 seeds: |Δx|/σ < 2 should hold for ~95 % of parameters.
    let truth = left_truth();
    let spec = FitOptions::default().spec;
    let lm = LmSettings::default();
    let (mut inside2, mut total) = (0usize, 0usize);
    let mut sigma_ratio = Vec::new();
    for seed in 0..50u64 {
        let pts = workspace_points(40, 1000 + seed);
        let s = samples(&truth, &pts, 0.5, 2000 + seed);
        let w = vec![1.0; s.len()];
        let p = ModelParams::new(&truth, spec).unwrap();
        let x0 = p.param_values();
        let (p, _) = solve(p, &s, &w, &lm, "coverage").unwrap();
        let stats = optimum_stats(&p, &s, &w).unwrap();
        let dx = p.param_values() - x0;
        for i in 0..dx.len() {
            let sd = stats.covariance[(i, i)].sqrt();
            total += 1;
            if dx[i].abs() / sd < 2.0 {
                inside2 += 1;
            }
        }
        sigma_ratio.push(stats.sigma_px / 0.5);
    }
    let frac = inside2 as f64 / total as f64;
    eprintln!("coverage |Δx|/σ < 2: {frac:.3} of {total}");
    assert!((0.88..=0.99).contains(&frac), "coverage {frac}");
    let mean_ratio = sigma_ratio.iter().sum::<f64>() / sigma_ratio.len() as f64;
    assert!((0.9..1.1).contains(&mean_ratio), "σ̂/σ {mean_ratio}");
}

#[test]
fn extrinsics_only_recovers_a_moved_camera_even_from_planar_points() {
    let truth = left_truth();
    let pts: Vec<Vector3<f64>> = workspace_points(40, 4)
        .into_iter()
        .map(|p| Vector3::new(p[0], p[1], 0.2))
        .filter(|p| truth.project(p).map(|q| inside(&q)).unwrap_or(false))
        .collect();
    let s = samples(&truth, &pts, 0.0, 0);
    let mut start = truth.clone();
    let rot = nalgebra::Rotation3::from_scaled_axis(Vector3::new(0.0, 0.0, 0.017));
    start.c += Vector3::new(0.005, 0.0, 0.0);
    start.a = rot * start.a;
    start.h = rot * start.h;
    start.v = rot * start.v;
    start.o = rot * start.o;
    let o = FitOptions::default().with_fit_set(FitSet::Extrinsics);
    let fit = static_fit(&s, Some(&start), &o).unwrap();
    assert!(fit.rms_px < 1e-6, "rms {}", fit.rms_px);
    assert!((fit.model.c - truth.c).norm() < 1e-8);
    // The same planar data cannot give intrinsics.
    let e = static_fit(&s, Some(&start), &FitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("plane"), "{e}");
}

#[test]
fn degenerate_data_are_errors_naming_the_cause() {
    let truth = left_truth();
    let o = FitOptions::default();
    let pts = workspace_points(40, 5);
    let s = samples(&truth, &pts, 0.0, 0);
    // Too few.
    let e = static_fit(&s[..5], Some(&truth), &o).unwrap_err();
    assert!(matches!(e, HipsError::DegenerateData { .. }), "{e}");
    assert!(e.to_string().contains("parameters"), "{e}");
    // On a line.
    let a = pts[0];
    let line: Vec<Sample> = (0..20)
        .map(|i| a + Vector3::new(0.01, 0.005, 0.002) * i as f64)
        .map(|p| Sample::new(p, truth.project(&p).unwrap()))
        .collect();
    let e = static_fit(&line, Some(&truth), &o).unwrap_err();
    assert!(e.to_string().contains("line"), "{e}");
    let e = static_fit(&line, None, &o).unwrap_err();
    assert!(e.to_string().contains("line"), "{e}");
    // Behind the camera.
    let mut behind = s.clone();
    behind[7].point = truth.c - truth.a * 0.3;
    let e = static_fit(&behind, Some(&truth), &o).unwrap_err();
    assert!(e.to_string().contains("sample 7"), "{e}");
    // NaN.
    let mut nan = s.clone();
    nan[3].pixel = Vector2::new(f64::NAN, 1.0);
    let e = static_fit(&nan, Some(&truth), &o).unwrap_err();
    assert!(matches!(e, HipsError::NotFinite { .. }), "{e}");
}

#[test]
fn outliers_are_rejected_and_reported() {
    let truth = left_truth();
    let pts = workspace_points(40, 6);
    let mut s = samples(&truth, &pts, 0.3, 11);
    for &i in &[4usize, 19, 33] {
        s[i].pixel += Vector2::new(25.0, -18.0);
    }
    let o = FitOptions {
        outliers: Some(OutlierRejection::default()),
        ..FitOptions::default()
    };
    let fit = static_fit(&s, Some(&truth), &o).unwrap();
    assert_eq!(fit.rejected, vec![4, 19, 33]);
    assert_eq!(fit.used, 37);
    assert!(fit.rms_px < 0.5, "rms {}", fit.rms_px);
    assert!(max_pixel_difference(&fit.model, &truth, &pts) < 1.0);
    // Without rejection the gross errors pull the model.
    let plain = static_fit(&s, Some(&truth), &FitOptions::default()).unwrap();
    assert!(plain.rms_px > 3.0, "rms {}", plain.rms_px);
    // A Cauchy loss down-weights them.
    let c = FitOptions {
        loss: RobustLoss::Cauchy { k_px: 1.0 },
        ..FitOptions::default()
    };
    let fit = static_fit(&s, Some(&truth), &c).unwrap();
    assert!(fit.robust_weights[4] < 0.01 && fit.robust_weights[0] > 0.5);
    // (Sample 19 is at the edge of the data: a little weight there still bends the model, so
    // compare where the inliers are.)
    let inliers: Vec<_> = (0..40)
        .filter(|i| ![4, 19, 33].contains(i))
        .map(|i| pts[i])
        .collect();
    assert!(max_pixel_difference(&fit.model, &truth, &inliers) < 1.0);
}

#[test]
fn online_refit_weights_the_newest_samples() {
    let truth = left_truth();
    let pre = samples(&truth, &workspace_points(40, 7), 0.5, 1);
    let fit = static_fit(&pre, Some(&truth), &FitOptions::default()).unwrap();
    let static_model = fit.model.clone();
    let mut est = OnlineEstimator::from_static(
        pre.clone(),
        fit,
        WeightPolicy::paper(),
        FitOptions::default(),
    )
    .unwrap();
    // Transition samples near one place, seen through a camera that has drifted by 2 px.
    let mut shifted = truth.clone();
    shifted.h += shifted.a * 2.0;
    let local = workspace_points(1500, 8);
    let near: Vec<_> = local
        .into_iter()
        .filter(|p| (p - Vector3::new(0.55, 0.0, 0.2)).norm() < 0.08)
        .take(20)
        .collect();
    assert_eq!(near.len(), 20);
    for s in samples(&shifted, &near, 0.0, 0) {
        est.add(s).unwrap();
    }
    let w = est.weighted_samples();
    assert_eq!(w[39].weight, 1.0);
    assert_eq!(w[40].weight, 1.0);
    assert_eq!(w[59].weight, 20.0);
    let refit = est.refit().unwrap();
    let newest = refit.residuals_px[59].unwrap().norm();
    // Locally the refit follows the drifted camera; the static model is 2 px off there.
    let q_true = shifted.project(&near[19]).unwrap();
    let before = (static_model.project(&near[19]).unwrap() - q_true).norm();
    assert!(before > 1.5, "static residual {before}");
    assert!(
        newest < 0.4 * before,
        "newest residual {newest} vs {before}"
    );
    let mut bad = Sample::new(Vector3::zeros(), Vector2::zeros());
    bad.point[1] = f64::INFINITY;
    assert!(est.add(bad).is_err());
    assert_eq!(est.transition_len(), 20);
}

#[test]
fn online_refit_on_degenerate_data_is_refused_and_keeps_the_old_model() {
    // An on-line estimator whose samples all lie on one line (a preplan that never left a
    // straight path, and a transition sample on the same line): the refit is refused as
    // degenerate, and the current model and the last fit stay what they were.
    let truth = left_truth();
    let start = perturbed(&truth);
    let a = workspace_points(1, 3)[0];
    let on_line = |i: usize| {
        let p = a + Vector3::new(0.01, 0.005, 0.002) * i as f64;
        Sample::new(p, truth.project(&p).unwrap())
    };
    let pre: Vec<Sample> = (0..20).map(on_line).collect();
    let mut est = OnlineEstimator::new(
        pre,
        start.clone(),
        WeightPolicy::paper(),
        FitOptions::default(),
    )
    .unwrap();
    est.add(on_line(20)).unwrap();
    let e = est.refit().unwrap_err();
    assert!(matches!(e, HipsError::DegenerateData { .. }), "{e}");
    assert!(e.to_string().contains("line"), "{e}");
    assert_eq!(est.model(), &start);
    assert!(est.last_fit().is_none());
    // Too few samples: also refused, model kept.
    let mut few = OnlineEstimator::new(
        (0..3).map(on_line).collect(),
        start.clone(),
        WeightPolicy::paper(),
        FitOptions::default(),
    )
    .unwrap();
    assert!(matches!(few.refit(), Err(HipsError::DegenerateData { .. })));
    assert_eq!(few.model(), &start);
    // A non-finite transition sample is refused with its place, before any fit.
    let mut nan = on_line(21);
    nan.pixel.x = f64::NAN;
    let e = est.add(nan).unwrap_err();
    assert!(e.to_string().contains("transition"), "{e}");
    assert_eq!(est.transition_len(), 1);
}

#[test]
fn coplanar_points_are_refused_when_intrinsics_are_fitted() {
    // A preplan whose fiducial positions all lie in one plane cannot separate the focal
    // length from the distance: refused, naming the plane.
    let truth = left_truth();
    let a = workspace_points(1, 4)[0];
    let (u, v) = (
        Vector3::new(0.02, 0.0, 0.01),
        Vector3::new(0.0, 0.02, 0.003),
    );
    let plane: Vec<Sample> = (0..6)
        .flat_map(|i| (0..6).map(move |j| a + u * i as f64 + v * j as f64))
        .map(|p| Sample::new(p, truth.project(&p).unwrap()))
        .collect();
    let e = static_fit(&plane, Some(&truth), &FitOptions::default()).unwrap_err();
    assert!(matches!(e, HipsError::DegenerateData { .. }), "{e}");
    assert!(e.to_string().contains("plane"), "{e}");
}
