//! Speed of the camera fits: the On-Line HIPS refit of 60 samples (40 preplan + 20
//! transition, warm-started) must be well under 1 ms; the static fit of 40 samples from a
//! perturbed start and the DLT for reference.
//!
//! Run: `cargo bench -p hips --bench estimate`.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use hips::camera::CameraModel;
use hips::estimate::{dlt_cahv, static_fit, FitOptions, OnlineEstimator, Sample, WeightPolicy};
use nalgebra::{Vector2, Vector3};

fn truth() -> CameraModel {
    CameraModel::cahvor(
        Vector3::new(0.09147, -0.05154, 0.13049),
        Vector3::new(0.932, 0.050, 0.359),
        Vector3::new(265.423, 355.507, 110.901),
        Vector3::new(36.251, 2.523, 367.422),
        Vector3::new(0.920, 0.048, 0.388),
        Vector3::new(0.000, -0.275, 0.0482),
    )
    .expect("valid model")
}

/// Deterministic points in front of the camera and their pixels with a ±0.5 px pattern.
fn samples(model: &CameraModel, n: usize, offset: usize) -> Vec<Sample> {
    (0..n)
        .map(|i| {
            let k = (i + offset) as f64;
            let p = Vector3::new(
                0.45 + 0.25 * ((k * 0.37).sin() * 0.5 + 0.5),
                -0.15 + 0.3 * ((k * 0.73).cos() * 0.5 + 0.5),
                0.05 + 0.25 * ((k * 1.31).sin() * 0.5 + 0.5),
            );
            let q = model.project(&p).expect("in front");
            let noise = Vector2::new(0.5 * (k * 2.1).sin(), 0.5 * (k * 3.7).cos());
            Sample::new(p, q + noise)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = truth();
    let pre = samples(&m, 40, 0);
    let trans = samples(&m, 20, 1000);
    let opts = FitOptions::default();
    let fit = static_fit(&pre, Some(&m), &opts).expect("static fit");
    let mut est =
        OnlineEstimator::from_static(pre.clone(), fit, WeightPolicy::paper(), opts.clone())
            .expect("estimator");
    for s in &trans[..19] {
        est.add(*s).expect("sample");
        est.refit().expect("refit");
    }
    // The approach's step: add the 20th transition sample, refit all 60 warm-started.
    let newest = trans[19];
    c.bench_function("online_add_and_refit_60_samples", |b| {
        b.iter_batched(
            || est.clone(),
            |mut e| {
                e.add(newest).expect("sample");
                black_box(e.refit().expect("refit").rms_px)
            },
            BatchSize::SmallInput,
        )
    });
    let mut start = m.clone();
    start.c += Vector3::new(0.004, -0.002, 0.003);
    c.bench_function("static_fit_40_samples_perturbed_start", |b| {
        b.iter(|| black_box(static_fit(&pre, Some(&start), &opts).expect("fit").rms_px))
    });
    c.bench_function("dlt_40_samples", |b| {
        b.iter(|| black_box(dlt_cahv(&pre).expect("dlt").c))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
