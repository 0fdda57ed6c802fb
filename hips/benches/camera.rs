//! Camera-model throughput: CAHVOR and CAHVORE projection of 10⁶ points, unprojection of 10⁵
//! pixels. Run: `cargo bench -p hips --bench camera -- --sample-size 10`.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use hips::camera::CameraModel;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's truth left camera (cm), A and O normalised.
fn cahvor() -> CameraModel {
    CameraModel::cahvor(
        Vector3::new(9.147, -5.154, 13.049),
        Vector3::new(0.932, 0.050, 0.359),
        Vector3::new(265.423, 355.507, 110.901),
        Vector3::new(36.251, 2.523, 367.422),
        Vector3::new(0.920, 0.048, 0.388),
        Vector3::new(0.0, -0.275, 0.0482),
    )
    .expect("valid model")
}

/// An equidistant fisheye with pupil motion (m), as `cahvore_fisheye_L0` of the vectors.
fn cahvore() -> CameraModel {
    CameraModel::cahvore(
        Vector3::new(-0.0374, -0.1997, -0.3683),
        Vector3::new(0.12733457491763028, 0.18054007669439776, 0.9752903089530457),
        Vector3::new(378.93784009680394, -7.459060124660851, 477.2884198939104),
        Vector3::new(142.10164832890052, 377.3598166820701, 305.21884000808967),
        Vector3::new(0.11168886446731371, 0.1977775760737128, 0.973863249104518),
        Vector3::new(0.0015, 0.021, -0.0048),
        Vector3::new(0.0042, 0.0021, -0.0006),
        0.0,
    )
    .expect("valid model")
}

fn points(m: &CameraModel, n: usize, range: f64, max_angle: f64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let u = m.o.cross(&Vector3::new(0.3, -0.5, 0.8)).normalize();
    let w = m.o.cross(&u);
    (0..n)
        .map(|_| {
            let ang = max_angle * rng.gen_range(0.0f64..1.0).sqrt();
            let az = rng.gen_range(0.0..std::f64::consts::TAU);
            let d = ang.cos() * m.o + ang.sin() * (az.cos() * u + az.sin() * w);
            m.c + range * rng.gen_range(0.5..2.0) * d
        })
        .collect()
}

fn pixels(m: &CameraModel, n: usize) -> Vec<Vector2<f64>> {
    let i = m.internal();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    (0..n)
        .map(|_| {
            Vector2::new(
                rng.gen_range(0.0..2.0 * i.hc),
                rng.gen_range(0.0..2.0 * i.vc),
            )
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let models = [("cahvor", cahvor(), 100.0), ("cahvore_L0", cahvore(), 1.0)];
    let mut g = c.benchmark_group("camera");
    for (name, m, range) in &models {
        let pts = points(m, 1_000_000, *range, 0.8);
        g.throughput(Throughput::Elements(pts.len() as u64));
        g.bench_function(format!("{name}/project_1e6"), |b| {
            b.iter(|| {
                let mut ok = 0usize;
                for p in &pts {
                    if let Ok(q) = m.project(black_box(p)) {
                        ok += (q.x > 0.0) as usize;
                    }
                }
                ok
            })
        });
        let px = pixels(m, 100_000);
        g.throughput(Throughput::Elements(px.len() as u64));
        g.bench_function(format!("{name}/unproject_1e5"), |b| {
            b.iter(|| {
                let mut ok = 0usize;
                for q in &px {
                    if let Ok(r) = m.unproject(black_box(q)) {
                        ok += (r.direction.z > 0.0) as usize;
                    }
                }
                ok
            })
        });
        let few = &pts[..100_000];
        g.throughput(Throughput::Elements(few.len() as u64));
        g.bench_function(format!("{name}/project_with_param_jacobian_1e5"), |b| {
            b.iter(|| {
                let mut s = 0.0;
                for p in few {
                    if let Ok((_, _, j)) = m.project_with_param_jacobian(black_box(p)) {
                        s += j[(0, 0)];
                    }
                }
                s
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
