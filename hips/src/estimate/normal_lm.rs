//! Levenberg–Marquardt on the normal equations, for warm starts next to the optimum: the
//! On-Line HIPS refit (eq. 2) and the bundle refit ([`crate::estimate::bundle`]), which run at
//! every step of the approach. [`minimise_normal`] takes any [`NormalProblem`];
//! [`solve_normal`] is the one-camera case.
//!
//! Why not the `levenberg-marquardt` crate here: the crate (minpack's lmder) takes a pivoted
//! QR of the whole 2N × n weighted Jacobian at every iteration. For N = 60 samples and
//! n = 16 CAHVOR parameters that QR alone was about 60 µs per iteration, half the refit
//! (`cargo bench -p hips --bench estimate`). Near the optimum the normal equations
//! JᵀWJ δ = −JᵀW r (n × n, formed with one matrix product and solved by Cholesky) give the
//! same steps at a fraction of the cost. The crate stays the solver of the Static fits, which
//! may start far away (from the DLT); the unit tests check that both reach the same optimum.
//!
//! Damping follows Nielsen (1999): D = diag(JᵀWJ) (Marquardt's scaling, so the very
//! different units of the parameters — rad, m, px — do not matter), λ from the gain ratio.
//! The cost is ½ Σ W |r|² (px²); a point that does not project at a trial step rejects the
//! step.

use nalgebra::{Cholesky, DMatrix, DVector, Vector3};

use crate::error::{HipsError, Result};
use crate::estimate::problem::{check_weight_count, LmOutcome, LmSettings, ParamModel};
use crate::estimate::sample::Sample;

/// Initial damping λ (dimensionless, on Marquardt's scaling D = diag(JᵀWJ)); small: a warm
/// start.
const LAMBDA_START: f64 = 1e-6;
/// Damping beyond which no step reduces the cost.
const LAMBDA_MAX: f64 = 1e16;

/// ½ Σ W |π(P_i) − q_i|² (px²), or `None` when a sample with weight > 0 does not project.
fn cost<P: ParamModel>(
    model: &P,
    points: &[Vector3<f64>],
    samples: &[Sample],
    w: &[f64],
) -> Option<f64> {
    let mut c = 0.0;
    for (i, q) in model.project_points(points).into_iter().enumerate() {
        if w[i] == 0.0 {
            continue;
        }
        let q = q.ok()?;
        c += 0.5 * w[i] * (q - samples[i].pixel).norm_squared();
    }
    Some(c)
}

/// Weighted Jacobian √W·J (2N × n) into `j` and the weighted residuals √W·r into `r`.
fn linearise<P: ParamModel>(
    model: &P,
    samples: &[Sample],
    sqrt_w: &[f64],
    j: &mut DMatrix<f64>,
    r: &mut DVector<f64>,
) -> Result<()> {
    j.fill(0.0);
    r.fill(0.0);
    for (i, s) in samples.iter().enumerate() {
        let w = sqrt_w[i];
        if w == 0.0 {
            continue;
        }
        let q = model.write_param_jacobian(&s.point, w, j, 2 * i)?;
        r[2 * i] = w * (q[0] - s.pixel[0]);
        r[2 * i + 1] = w * (q[1] - s.pixel[1]);
    }
    Ok(())
}

/// A least-squares problem for [`minimise_normal`]: parameters, cost, linearisation.
pub trait NormalProblem {
    /// Number of parameters n.
    fn param_count(&self) -> usize;
    /// Number of (weighted) residuals m.
    fn residual_count(&self) -> usize;
    /// The current parameter values.
    fn values(&self) -> DVector<f64>;
    /// Set the parameter values; an error rejects a trial step.
    fn set_values(&mut self, x: &DVector<f64>) -> Result<()>;
    /// ½ |r|² at the current values, or `None` where it is not defined (a point that does not
    /// project): the step is rejected.
    fn cost(&self) -> Option<f64>;
    /// The (weighted) Jacobian J (m × n) into `j` and the residuals r into `r` at the current
    /// values.
    fn linearise(&self, j: &mut DMatrix<f64>, r: &mut DVector<f64>) -> Result<()>;
}

/// One camera's weighted samples as a [`NormalProblem`].
struct CameraNormal<'a, P: ParamModel> {
    model: P,
    samples: &'a [Sample],
    points: Vec<Vector3<f64>>,
    w: Vec<f64>,
    sqrt_w: Vec<f64>,
}

impl<P: ParamModel> NormalProblem for CameraNormal<'_, P> {
    fn param_count(&self) -> usize {
        self.model.param_count()
    }
    fn residual_count(&self) -> usize {
        2 * self.samples.len()
    }
    fn values(&self) -> DVector<f64> {
        self.model.param_values()
    }
    fn set_values(&mut self, x: &DVector<f64>) -> Result<()> {
        self.model.set_param_values(x)
    }
    fn cost(&self) -> Option<f64> {
        cost(&self.model, &self.points, self.samples, &self.w)
    }
    fn linearise(&self, j: &mut DMatrix<f64>, r: &mut DVector<f64>) -> Result<()> {
        linearise(&self.model, self.samples, &self.sqrt_w, j, r)
    }
}

/// Minimise ½ Σ w_i |π(P_i; x) − q_i|² from the model's current values with
/// Levenberg–Marquardt on the normal equations. Same contract as
/// [`crate::estimate::problem::solve`]: `weights[i]` is the effective weight of sample i,
/// every sample with weight > 0 must project at the start (the error names it), `what` names
/// the fit in errors. Stops on `settings.ftol` (relative cost reduction), `settings.xtol`
/// (relative step), `settings.gtol` (scaled gradient) or after `patience · (n + 1)`
/// evaluations.
pub fn solve_normal<P: ParamModel>(
    model: P,
    samples: &[Sample],
    weights: &[f64],
    settings: &LmSettings,
    what: &str,
) -> Result<(P, LmOutcome)> {
    check_weight_count(samples, weights, what)?;
    let w: Vec<f64> = weights.iter().map(|w| w.max(0.0)).collect();
    let mut problem = CameraNormal {
        model,
        samples,
        points: samples.iter().map(|s| s.point).collect(),
        sqrt_w: w.iter().map(|w| w.sqrt()).collect(),
        w,
    };
    let outcome = minimise_normal(&mut problem, settings).map_err(|e| match e {
        StartError::Linearise(e) => HipsError::DegenerateData {
            reason: format!("{what}: a sample does not project with the starting model: {e}"),
        },
        StartError::Other(e) => e,
    })?;
    Ok((problem.model, outcome))
}

/// Why [`minimise_normal`] failed: at the start (the problem cannot be linearised there) or
/// later.
pub enum StartError {
    /// The problem could not be linearised at the start values.
    Linearise(HipsError),
    /// Any other error (restoring the last accepted values, a later linearisation).
    Other(HipsError),
}

/// Levenberg–Marquardt on the normal equations JᵀJ δ = −Jᵀr for any [`NormalProblem`], from
/// its current values; ends at the last accepted values. Stopping rules as
/// [`solve_normal`].
pub fn minimise_normal<N: NormalProblem>(
    problem: &mut N,
    settings: &LmSettings,
) -> std::result::Result<LmOutcome, StartError> {
    let n = problem.param_count();
    let mut j = DMatrix::zeros(problem.residual_count(), n);
    let mut r = DVector::zeros(problem.residual_count());
    let mut x = problem.values();
    problem
        .linearise(&mut j, &mut r)
        .map_err(StartError::Linearise)?;
    let mut f = 0.5 * r.norm_squared();
    let mut evaluations = 1;
    let max_evaluations = settings.patience.max(1) * (n + 1);
    let mut lambda = LAMBDA_START;
    let mut nu = 2.0;
    let termination = loop {
        // Jᵀ once, then a matrix product (nalgebra's blocked GEMM), not `tr_mul`'s column dot
        // products: on the bundle with tag corners (1200 × 40) it was half the refit's time.
        let jt = j.transpose();
        let a = &jt * &j;
        let g = &jt * &r;
        // gtol: the largest cosine between the residual and a Jacobian column.
        let r_norm = r.norm();
        let cos_max = (0..n)
            .map(|c| {
                let d = a[(c, c)].sqrt() * r_norm;
                if d > 0.0 {
                    (g[c] / d).abs()
                } else {
                    0.0
                }
            })
            .fold(0.0f64, f64::max);
        if f == 0.0 || cos_max <= settings.gtol {
            break "Orthogonal".to_string();
        }
        let d_max = (0..n).map(|c| a[(c, c)]).fold(0.0f64, f64::max);
        // Inner loop: raise λ until a step reduces the cost.
        let accepted = loop {
            if evaluations >= max_evaluations {
                break None;
            }
            if lambda > LAMBDA_MAX {
                break None;
            }
            let mut m = a.clone();
            for c in 0..n {
                m[(c, c)] += lambda * a[(c, c)].max(1e-12 * d_max);
            }
            let Some(ch) = Cholesky::new(m) else {
                lambda *= nu;
                nu *= 2.0;
                continue;
            };
            let step = -ch.solve(&g);
            let x_new = &x + &step;
            evaluations += 1;
            let f_new = match problem.set_values(&x_new) {
                Ok(()) => problem.cost(),
                Err(_) => None,
            };
            let predicted = -(step.dot(&g) + 0.5 * step.dot(&(&a * &step)));
            match f_new {
                Some(f_new) if f_new < f && predicted > 0.0 => {
                    let rho = (f - f_new) / predicted;
                    lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                    nu = 2.0;
                    break Some((x_new, step, f_new));
                }
                _ => {
                    lambda *= nu;
                    nu *= 2.0;
                }
            }
        };
        let Some((x_new, step, f_new)) = accepted else {
            // Back to the last accepted parameters.
            problem.set_values(&x).map_err(StartError::Other)?;
            break if evaluations >= max_evaluations {
                "LostPatience".to_string()
            } else {
                "NoImprovementPossible".to_string()
            };
        };
        let ftol_hit = (f - f_new) <= settings.ftol * f;
        let xtol_hit = step.norm() <= settings.xtol * (x_new.norm() + settings.xtol);
        x = x_new;
        f = f_new;
        if ftol_hit || xtol_hit {
            break format!("Converged {{ ftol: {ftol_hit}, xtol: {xtol_hit} }}");
        }
        problem
            .linearise(&mut j, &mut r)
            .map_err(StartError::Other)?;
    };
    Ok(LmOutcome {
        evaluations,
        termination,
        cost: f,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{FitSet, ModelParams};
    use crate::estimate::problem::solve;
    use crate::estimate::{static_fit, FitOptions, Solver};
    use crate::testutil::*;

    fn both(start: &crate::camera::CameraModel, s: &[Sample], fit: FitSet) -> (f64, f64, f64) {
        let minpack = FitOptions::default().with_fit_set(fit);
        let normal = FitOptions {
            solver: Solver::NormalEquations,
            ..minpack.clone()
        };
        let a = static_fit(s, Some(start), &minpack).unwrap();
        let b = static_fit(s, Some(start), &normal).unwrap();
        let d = max_pixel_difference(&a.model, &b.model, &workspace_points(30, 77));
        (d, a.rms_px, b.rms_px)
    }

    #[test]
    fn reaches_the_same_optimum_as_the_crate_on_noisy_data() {
        let truth = left_truth();
        for seed in 0..5 {
            let s = samples(&truth, &workspace_points(60, seed), 0.5, seed);
            for fit in [FitSet::All, FitSet::Linear, FitSet::Extrinsics] {
                // Warm (the refit's case) and perturbed starts.
                for start in [truth.clone(), perturbed(&truth)] {
                    let (d, ra, rb) = both(&start, &s, fit);
                    assert!(d < 1e-6, "seed {seed} {fit:?}: models differ by {d} px");
                    assert!((ra - rb).abs() < 1e-9, "rms {ra} vs {rb}");
                }
            }
        }
    }

    #[test]
    fn recovers_a_known_model_from_noise_free_data() {
        let truth = right_truth();
        let s = samples(&truth, &workspace_points(40, 3), 0.0, 0);
        let o = FitOptions {
            solver: Solver::NormalEquations,
            ..FitOptions::default()
        };
        let fit = static_fit(&s, Some(&perturbed(&truth)), &o).unwrap();
        assert!(fit.rms_px < 1e-7, "rms {}", fit.rms_px);
        let d = max_pixel_difference(&fit.model, &truth, &workspace_points(30, 4));
        assert!(d < 1e-6, "{d}");
    }

    #[test]
    fn never_ends_above_the_start_cost_and_counts_evaluations() {
        let truth = left_truth();
        let s = samples(&truth, &workspace_points(40, 9), 0.5, 9);
        let w = vec![1.0; s.len()];
        let start = ModelParams::new(&perturbed(&truth), FitOptions::default().spec).unwrap();
        let points: Vec<_> = s.iter().map(|x| x.point).collect();
        let f0 = cost(&start, &points, &s, &w).unwrap();
        let (p, out) = solve_normal(start.clone(), &s, &w, &LmSettings::default(), "test").unwrap();
        assert!(out.cost < f0 * 1e-2, "{} vs {f0}", out.cost);
        assert!(out.evaluations > 1);
        assert!(
            out.termination.starts_with("Converged"),
            "{}",
            out.termination
        );
        // Same cost as the crate's solve from the same start.
        let (_, crate_out) = solve(start, &s, &w, &LmSettings::default(), "test").unwrap();
        assert!((out.cost - crate_out.cost).abs() < 1e-9 * crate_out.cost.max(1.0));
        assert!((cost(&p, &points, &s, &w).unwrap() - out.cost).abs() < 1e-12);
    }

    #[test]
    fn without_tolerances_it_stops_on_its_budget_at_the_last_accepted_model() {
        let truth = left_truth();
        let s = samples(&truth, &workspace_points(40, 2), 0.5, 2);
        let w = vec![1.0; s.len()];
        let start = ModelParams::new(&perturbed(&truth), FitOptions::default().spec).unwrap();
        let never = LmSettings {
            ftol: 0.0,
            xtol: 0.0,
            gtol: 0.0,
            patience: 2,
        };
        let (p, out) = solve_normal(start, &s, &w, &never, "test").unwrap();
        assert!(
            out.termination == "LostPatience" || out.termination == "NoImprovementPossible",
            "{}",
            out.termination
        );
        assert!(out.evaluations <= 2 * (p.len() + 1));
        // The model is the last accepted one, never a rejected trial.
        let points: Vec<_> = s.iter().map(|x| x.point).collect();
        assert!((cost(&p, &points, &s, &w).unwrap() - out.cost).abs() < 1e-9);
    }

    #[test]
    fn a_sample_behind_the_start_camera_is_an_error() {
        let truth = left_truth();
        let mut s = samples(&truth, &workspace_points(40, 1), 0.0, 0);
        s[5].point = truth.c - 0.5 * truth.a;
        let w = vec![1.0; s.len()];
        let start = ModelParams::new(&truth, FitOptions::default().spec).unwrap();
        let e = solve_normal(start, &s, &w, &LmSettings::default(), "refit").unwrap_err();
        assert!(e.to_string().contains("refit"), "{e}");
        let short = solve_normal(
            ModelParams::new(&truth, FitOptions::default().spec).unwrap(),
            &s,
            &w[..3],
            &LmSettings::default(),
            "refit",
        );
        assert!(short.is_err());
    }
}
