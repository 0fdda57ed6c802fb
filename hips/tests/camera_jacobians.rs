//! Analytic Jacobians against central finite differences on random models (spec §6.5, §7).

mod common;

use common::*;
use hips::camera::{CameraModel, ModelKind};
use nalgebra::{DMatrix, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The JPL parameter vector C, A, H, V, O, R, E (as many as the model has).
fn jpl_vec(m: &CameraModel) -> Vec<f64> {
    let mut v = Vec::new();
    for x in [&m.c, &m.a, &m.h, &m.v, &m.o, &m.r, &m.e] {
        v.extend(x.iter().copied());
    }
    v.truncate(m.jpl_param_count());
    v
}

/// The model with raw JPL numbers (no renormalisation of A and O: the derivative is the
/// free-vector one).
fn with_jpl(m: &CameraModel, x: &[f64]) -> CameraModel {
    let mut out = m.clone();
    let fields: [&mut Vector3<f64>; 7] = [
        &mut out.c, &mut out.a, &mut out.h, &mut out.v, &mut out.o, &mut out.r, &mut out.e,
    ];
    for (k, fld) in fields.into_iter().enumerate() {
        if 3 * k + 2 < x.len() {
            *fld = Vector3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
        }
    }
    if matches!(m.kind, ModelKind::Cahv) {
        out.o = out.a;
    }
    out
}

fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, rel: f64, what: &str) {
    for k in 0..a.ncols() {
        let scale = a.column(k).abs().max().max(b.column(k).abs().max());
        for i in 0..a.nrows() {
            let err = (a[(i, k)] - b[(i, k)]).abs();
            assert!(
                err <= rel * scale + 1e-9,
                "{what} [{i},{k}]: analytic {} vs FD {} (err {err}, column scale {scale})",
                a[(i, k)],
                b[(i, k)]
            );
        }
    }
}

/// Central difference with one Richardson step: error O(h⁴).
fn richardson<const N: usize>(
    h: f64,
    f: impl Fn(f64) -> nalgebra::SVector<f64, N>,
) -> nalgebra::SVector<f64, N> {
    let d = |t: f64| (f(t) - f(-t)) / (2.0 * t);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

/// `F′/(1 + r0)` of the radial polynomial at a ray direction: 1 for no distortion, 0 at the
/// fold.
fn fold_margin(m: &CameraModel, dir: &Vector3<f64>) -> f64 {
    let th = dir.dot(&m.o).clamp(-1.0, 1.0).acos();
    let rho = match m.kind {
        ModelKind::Cahv => return 1.0,
        ModelKind::Cahvor => th.tan(),
        ModelKind::Cahvore { linearity: l } if l > 1e-15 => (l * th).tan() / l,
        ModelKind::Cahvore { linearity: l } if l < -1e-15 => (l * th).sin() / l,
        ModelKind::Cahvore { .. } => th,
    };
    let t = rho * rho;
    (1.0 + m.r[0] + 3.0 * m.r[1] * t + 5.0 * m.r[2] * t * t) / (1.0 + m.r[0])
}

fn max_angle(m: &CameraModel) -> f64 {
    match m.kind {
        ModelKind::Cahvore { linearity } if linearity < 0.3 => 1.6,
        _ => 0.8,
    }
}

#[test]
fn projection_jacobians_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut checked = [0; 5];
    for trial in 0..60 {
        let kind = trial % 5;
        let m = random_model(&mut rng, kind);
        let range = rng.gen_range(0.2..5.0);
        let p = random_point(&mut rng, &m, max_angle(&m), range);
        let Ok((q, dq_dp, dq_dj)) = m.project_with_param_jacobian(&p) else {
            continue;
        };
        assert_eq!(q, m.project(&p).unwrap());
        // ∂q/∂P.
        let mut fd = DMatrix::zeros(2, 3);
        for k in 0..3 {
            let h = 1e-6 * range;
            let mut pp = p;
            pp[k] += h;
            let qp = m.project(&pp).unwrap();
            pp[k] -= 2.0 * h;
            let qm = m.project(&pp).unwrap();
            fd.set_column(k, &((qp - qm) / (2.0 * h)));
        }
        let an = DMatrix::from_fn(2, 3, |i, j| dq_dp[(i, j)]);
        assert_close(&an, &fd, 1e-6, &format!("trial {trial} kind {kind} dq/dP"));
        // ∂q/∂(JPL).
        let x0 = jpl_vec(&m);
        let mut fd = DMatrix::zeros(2, x0.len());
        for k in 0..x0.len() {
            // Steps by group C, A, H, V, O, R, E: large enough to beat rounding, with
            // Richardson extrapolation against truncation.
            let h = [1e-4, 1e-5, 1e-1, 1e-1, 1e-5, 1e-4, 1e-3][k / 3];
            let d = richardson(h, |t| {
                let mut x = x0.clone();
                x[k] += t;
                with_jpl(&m, &x).project(&p).unwrap()
            });
            fd.set_column(k, &d);
        }
        assert_close(
            &dq_dj,
            &fd,
            1e-6,
            &format!("trial {trial} kind {kind} dq/dJPL"),
        );
        checked[kind as usize] += 1;
    }
    assert!(checked.iter().all(|&c| c >= 8), "{checked:?}");
}

#[test]
fn ray_partials_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut checked = [0; 5];
    for trial in 0..60 {
        let kind = trial % 5;
        let m = random_model(&mut rng, kind);
        let p = random_point(&mut rng, &m, max_angle(&m), 2.0);
        let Ok(q) = m.project(&p) else { continue };
        let ray = m.unproject(&q).unwrap();
        if fold_margin(&m, &ray.direction) < 0.2 {
            // Finite differences are meaningless right at a distortion fold.
            continue;
        }
        let mut fd_d = DMatrix::zeros(3, 2);
        let mut fd_o = DMatrix::zeros(3, 2);
        for k in 0..2 {
            let at = |t: f64| {
                let mut dq = Vector2::zeros();
                dq[k] = t;
                m.unproject(&(q + dq)).unwrap()
            };
            fd_d.set_column(k, &richardson(0.05, |t| at(t).direction));
            fd_o.set_column(k, &richardson(0.5, |t| at(t).origin - m.c));
        }
        let an_d = DMatrix::from_column_slice(3, 2, ray.d_direction_d_q.as_slice());
        let an_o = DMatrix::from_column_slice(3, 2, ray.d_origin_d_q.as_slice());
        assert_close(
            &an_d,
            &fd_d,
            1e-6,
            &format!("trial {trial} kind {kind} d dir/dq"),
        );
        let scale_o = fd_o.abs().max();
        assert!(
            (&an_o - &fd_o).abs().max() <= 1e-6 * scale_o + 1e-13,
            "trial {trial} kind {kind} d origin/dq: {an_o} vs {fd_o}"
        );
        if m.is_noncentral() {
            assert!(an_o.abs().max() > 0.0);
        } else {
            assert_eq!(an_o.abs().max(), 0.0);
        }
        checked[kind as usize] += 1;
    }
    assert!(checked.iter().all(|&c| c >= 8), "{checked:?}");
}

#[test]
fn on_axis_cahvore_jacobian_is_the_limit() {
    // At θ < 1e-8 the value is p′ = p (JPL) and the Jacobian is its limit θ → 0.
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for kind in [2, 3, 4] {
        let m = random_model(&mut rng, kind);
        let p = m.c + 1.5 * m.o;
        let (_, on_axis) = m.project_with_jacobian(&p).unwrap();
        let u = m.o.cross(&Vector3::x()).normalize();
        let (_, near) = m.project_with_jacobian(&(p + 1e-6 * u)).unwrap();
        assert!(
            (on_axis - near).abs().max() < 1e-4 * near.abs().max(),
            "kind {kind}: {on_axis} vs {near}"
        );
    }
}
