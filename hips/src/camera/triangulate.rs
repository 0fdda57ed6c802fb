//! Stereo triangulation (spec `camera-models.md` §9): the midpoint of closest approach of the
//! two pixel rays, and the reprojection-optimal point (Gauss–Newton from the midpoint), each with
//! its 3×3 covariance for isotropic pixel noise σ.
//!
//! Points, ray origins and covariances are in the models' world frame and length unit (both
//! models must share them); pixels follow `docs/conventions.md`. Works for central and
//! noncentral (CAHVORE, E ≠ 0) models alike: ray origins are the per-pixel ones.

use nalgebra::{DMatrix, Matrix2x3, Matrix3, Matrix3x4, Matrix4x3, Vector2, Vector3, Vector4};

use super::{CameraModel, Ray};
use crate::error::{HipsError, Result};

/// Rays closer to parallel than this (1 − (d0·d1)², ≈ the squared angle between them in rad²)
/// are refused: the point would be more than ~10⁶ baselines away, i.e. meaningless.
pub const MIN_RAY_SIN2: f64 = 1e-12;

/// Gauss–Newton stops when a step is below this, relative to max(|P|, 1).
const STEP_TOL: f64 = 1e-14;
/// Gauss–Newton iteration cap (it converges in 2–5 iterations on normal geometry).
const MAX_ITERATIONS: usize = 50;

/// Which point to return.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriangulationMethod {
    /// Midpoint of the closest approach of the two rays (fast, geometric).
    Midpoint,
    /// Maximum likelihood under iid Gaussian pixel noise: minimises the four reprojection
    /// errors, exact for every model kind.
    Optimal,
}

/// The closest approach of two rays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestApproach {
    /// Midpoint of the two closest points (world units).
    pub point: Vector3<f64>,
    /// Distances along ray 0 and ray 1 (unit directions, so world units) of the closest points.
    pub t: [f64; 2],
    /// Distance between the two closest points (world units).
    pub gap: f64,
}

/// A triangulated point.
#[derive(Debug, Clone, PartialEq)]
pub struct Triangulated {
    /// The point (world frame and units).
    pub point: Vector3<f64>,
    /// Its covariance (world units²) for pixel noise σ: first-order, from the method's own
    /// Jacobian (spec §9).
    pub covariance: Matrix3<f64>,
    /// Distances along the left and right rays of the midpoint's closest points (world units);
    /// the optimal method starts from that midpoint.
    pub ray_t: [f64; 2],
    /// Reprojection error at `point`, predicted minus observed pixels (mrcal's sign):
    /// (left x, left y, right x, right y), px.
    pub residual_px: Vector4<f64>,
    /// Gauss–Newton iterations taken (0 for the midpoint).
    pub iterations: usize,
}

/// Closest approach of two rays with unit directions. Errors when they are (near-)parallel
/// or when the closest point lies at or behind either origin (t ≤ 0: the rays diverge).
pub fn closest_approach(ray0: &Ray, ray1: &Ray) -> Result<ClosestApproach> {
    let (t0, t1) = ray_params(ray0, ray1)?;
    let p0 = ray0.origin + t0 * ray0.direction;
    let p1 = ray1.origin + t1 * ray1.direction;
    Ok(ClosestApproach {
        point: 0.5 * (p0 + p1),
        t: [t0, t1],
        gap: (p0 - p1).norm(),
    })
}

fn ray_params(ray0: &Ray, ray1: &Ray) -> Result<(f64, f64)> {
    let (d0, d1) = (&ray0.direction, &ray1.direction);
    let w = ray0.origin - ray1.origin;
    let b = d0.dot(d1);
    let m = d0.dot(&w);
    let n = d1.dot(&w);
    let den = 1.0 - b * b;
    if !(den >= MIN_RAY_SIN2) {
        return Err(HipsError::Triangulation {
            reason: format!(
                "the rays are parallel or nearly so (angle {:.3e} rad)",
                den.max(0.0).sqrt()
            ),
        });
    }
    let t0 = (b * n - m) / den;
    let t1 = (n - b * m) / den;
    if !(t0 > 0.0 && t1 > 0.0) {
        return Err(HipsError::Triangulation {
            reason: format!(
                "the rays diverge: closest approach at t = ({t0:.6e}, {t1:.6e}) along the \
                 left and right rays (must be > 0)"
            ),
        });
    }
    Ok((t0, t1))
}

fn check_inputs(q_left: &Vector2<f64>, q_right: &Vector2<f64>, sigma_px: f64) -> Result<()> {
    for (what, x) in [
        ("left pixel x", q_left.x),
        ("left pixel y", q_left.y),
        ("right pixel x", q_right.x),
        ("right pixel y", q_right.y),
        ("pixel sigma", sigma_px),
    ] {
        if !x.is_finite() {
            return Err(HipsError::NotFinite {
                what: what.into(),
                value: x,
            });
        }
    }
    if sigma_px < 0.0 {
        return Err(HipsError::Triangulation {
            reason: format!("pixel sigma must be >= 0, got {sigma_px} px"),
        });
    }
    Ok(())
}

/// Tangential part of a direction partial: the midpoint formula assumes unit directions.
fn tangent(d: &Vector3<f64>, dd: &Vector3<f64>) -> Vector3<f64> {
    dd - d * d.dot(dd)
}

/// ∂P_mid/∂(q_left, q_right) (3×4), forward-mode through the ray partials and the midpoint
/// formula.
fn midpoint_jacobian(r0: &Ray, r1: &Ray, t0: f64, t1: f64) -> Matrix3x4<f64> {
    let (d0, d1) = (&r0.direction, &r1.direction);
    let w = r0.origin - r1.origin;
    let b = d0.dot(d1);
    let m = d0.dot(&w);
    let n = d1.dot(&w);
    let den = 1.0 - b * b;
    let mut jm = Matrix3x4::zeros();
    for k in 0..4 {
        let zero = Vector3::zeros();
        let (do0, dd0, do1, dd1) = if k < 2 {
            (
                r0.d_origin_d_q.column(k).into_owned(),
                tangent(d0, &r0.d_direction_d_q.column(k).into_owned()),
                zero,
                zero,
            )
        } else {
            (
                zero,
                zero,
                r1.d_origin_d_q.column(k - 2).into_owned(),
                tangent(d1, &r1.d_direction_d_q.column(k - 2).into_owned()),
            )
        };
        let dw = do0 - do1;
        let db = dd0.dot(d1) + d0.dot(&dd1);
        let dm = dd0.dot(&w) + d0.dot(&dw);
        let dn = dd1.dot(&w) + d1.dot(&dw);
        let dden = -2.0 * b * db;
        let dt0 = (db * n + b * dn - dm - t0 * dden) / den;
        let dt1 = (dn - db * m - b * dm - t1 * dden) / den;
        let dp = 0.5 * (do0 + dt0 * d0 + t0 * dd0 + do1 + dt1 * d1 + t1 * dd1);
        jm.set_column(k, &dp);
    }
    jm
}

/// Pixels and stacked 4×3 Jacobian of both cameras at `p`.
fn project_both(
    left: &CameraModel,
    right: &CameraModel,
    p: &Vector3<f64>,
) -> Result<(Vector4<f64>, Matrix4x3<f64>)> {
    let fail = |side: &str, e: HipsError| HipsError::Triangulation {
        reason: format!(
            "the point ({:.6e}, {:.6e}, {:.6e}) does not project into the {side} camera: {e}",
            p.x, p.y, p.z
        ),
    };
    let (ql, jl): (Vector2<f64>, Matrix2x3<f64>) =
        left.project_with_jacobian(p).map_err(|e| fail("left", e))?;
    let (qr, jr): (Vector2<f64>, Matrix2x3<f64>) = right
        .project_with_jacobian(p)
        .map_err(|e| fail("right", e))?;
    let q = Vector4::new(ql.x, ql.y, qr.x, qr.y);
    let mut j = Matrix4x3::zeros();
    j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jl);
    j.fixed_view_mut::<2, 3>(2, 0).copy_from(&jr);
    Ok((q, j))
}

fn normal_inverse(j: &Matrix4x3<f64>, p: &Vector3<f64>) -> Result<Matrix3<f64>> {
    (j.transpose() * j)
        .try_inverse()
        .ok_or_else(|| HipsError::Triangulation {
            reason: format!(
                "the projection Jacobian is rank-deficient at ({:.6e}, {:.6e}, {:.6e})",
                p.x, p.y, p.z
            ),
        })
}

/// Midpoint triangulation of pixel `q_left` in `left` and `q_right` in `right`, with the
/// covariance σ²·J_m·J_mᵀ (J_m = ∂P/∂(q_left, q_right)) for pixel noise `sigma_px` (px).
pub fn triangulate_midpoint(
    left: &CameraModel,
    right: &CameraModel,
    q_left: &Vector2<f64>,
    q_right: &Vector2<f64>,
    sigma_px: f64,
) -> Result<Triangulated> {
    check_inputs(q_left, q_right, sigma_px)?;
    let r0 = left.unproject(q_left)?;
    let r1 = right.unproject(q_right)?;
    let ca = closest_approach(&r0, &r1)?;
    let jm = midpoint_jacobian(&r0, &r1, ca.t[0], ca.t[1]);
    let covariance = sigma_px * sigma_px * jm * jm.transpose();
    let (q, _) = project_both(left, right, &ca.point)?;
    Ok(Triangulated {
        point: ca.point,
        covariance,
        ray_t: ca.t,
        residual_px: q - Vector4::new(q_left.x, q_left.y, q_right.x, q_right.y),
        iterations: 0,
    })
}

/// Reprojection-optimal triangulation: Gauss–Newton on the four pixel residuals from the
/// midpoint, with covariance σ²(JᵀJ)⁻¹ at the optimum (spec §9).
pub fn triangulate_optimal(
    left: &CameraModel,
    right: &CameraModel,
    q_left: &Vector2<f64>,
    q_right: &Vector2<f64>,
    sigma_px: f64,
) -> Result<Triangulated> {
    check_inputs(q_left, q_right, sigma_px)?;
    let r0 = left.unproject(q_left)?;
    let r1 = right.unproject(q_right)?;
    let ca = closest_approach(&r0, &r1)?;
    let q_obs = Vector4::new(q_left.x, q_left.y, q_right.x, q_right.y);
    let mut p = ca.point;
    let (mut q, mut j) = project_both(left, right, &p)?;
    let mut cost = (q_obs - q).norm_squared();
    let mut iterations = 0;
    let mut converged = false;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let n_inv = normal_inverse(&j, &p)?;
        let mut step = n_inv * (j.transpose() * (q_obs - q));
        // Gauss–Newton with step halving, should a full step ever increase the cost.
        let mut accepted = None;
        for _ in 0..30 {
            let cand = p + step;
            if let Ok((qc, jc)) = project_both(left, right, &cand) {
                let c = (q_obs - qc).norm_squared();
                if c <= cost {
                    accepted = Some((cand, qc, jc, c));
                    break;
                }
            }
            step *= 0.5;
        }
        let Some((cand, qc, jc, c)) = accepted else {
            // No step lowers the cost: p is the minimum to rounding.
            converged = true;
            break;
        };
        let small = step.norm() <= STEP_TOL * p.norm().max(1.0);
        p = cand;
        q = qc;
        j = jc;
        cost = c;
        if small {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(HipsError::Triangulation {
            reason: format!(
                "Gauss-Newton did not converge in {MAX_ITERATIONS} iterations (cost {cost:e} px²)"
            ),
        });
    }
    let n_inv = normal_inverse(&j, &p)?;
    Ok(Triangulated {
        point: p,
        covariance: sigma_px * sigma_px * n_inv,
        ray_t: ca.t,
        residual_px: q - q_obs,
        iterations,
    })
}

/// Triangulate with the chosen method (see [`triangulate_midpoint`], [`triangulate_optimal`]).
pub fn triangulate(
    left: &CameraModel,
    right: &CameraModel,
    q_left: &Vector2<f64>,
    q_right: &Vector2<f64>,
    sigma_px: f64,
    method: TriangulationMethod,
) -> Result<Triangulated> {
    match method {
        TriangulationMethod::Midpoint => {
            triangulate_midpoint(left, right, q_left, q_right, sigma_px)
        }
        TriangulationMethod::Optimal => triangulate_optimal(left, right, q_left, q_right, sigma_px),
    }
}

/// Sensitivity of the optimal point to each camera's JPL parameters at `point`:
/// G_i = −(JᵀJ)⁻¹ J_iᵀ ∂π_i/∂θ_i (3×12/18/21, world units per parameter unit; columns in the
/// order C, A, H, V, O, R, E, A and O as free 3-vectors), returned as (left, right). First order,
/// exact at zero residual (spec §9).
pub fn model_sensitivity(
    left: &CameraModel,
    right: &CameraModel,
    point: &Vector3<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let fail = |side: &str, e: HipsError| HipsError::Triangulation {
        reason: format!("the point does not project into the {side} camera: {e}"),
    };
    let (_, jl, dl) = left
        .project_with_param_jacobian(point)
        .map_err(|e| fail("left", e))?;
    let (_, jr, dr) = right
        .project_with_param_jacobian(point)
        .map_err(|e| fail("right", e))?;
    let mut j = Matrix4x3::zeros();
    j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jl);
    j.fixed_view_mut::<2, 3>(2, 0).copy_from(&jr);
    let n_inv = normal_inverse(&j, point)?;
    let g = |ji: &Matrix2x3<f64>, di: &DMatrix<f64>| -> DMatrix<f64> {
        let a = -(n_inv * ji.transpose());
        let a = DMatrix::from_iterator(3, 2, a.iter().copied());
        a * di
    };
    Ok((g(&jl, &dl), g(&jr, &dr)))
}

/// Covariance (world units²) that the models' own uncertainty adds to an optimal point:
/// Σ G_i S_i G_iᵀ over the cameras that have a covariance `S_i` (the JPL `S` of a model file,
/// order C, A, H, V, O, R, E, in the models' world unit). Add it to the pixel-noise
/// covariance of [`triangulate_optimal`] (the two are independent).
pub fn model_covariance(
    left: &CameraModel,
    right: &CameraModel,
    point: &Vector3<f64>,
    s_left: Option<&DMatrix<f64>>,
    s_right: Option<&DMatrix<f64>>,
) -> Result<Matrix3<f64>> {
    let (gl, gr) = model_sensitivity(left, right, point)?;
    let mut cov = Matrix3::zeros();
    for (side, g, s) in [("left", gl, s_left), ("right", gr, s_right)] {
        let Some(s) = s else { continue };
        if s.shape() != (g.ncols(), g.ncols()) {
            return Err(HipsError::InvalidModel {
                reason: format!(
                    "the {side} covariance S is {}x{} but the {side} model has {} JPL parameters",
                    s.nrows(),
                    s.ncols(),
                    g.ncols()
                ),
            });
        }
        let c = &g * s * g.transpose();
        cov += Matrix3::from_fn(|i, k| c[(i, k)]);
    }
    Ok(cov)
}
