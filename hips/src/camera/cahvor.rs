//! CAHVOR (Gennery 2001): radial distortion of the 3-D point about the axis O through C
//! (spec §3, §6.2, §7.1). Central model: every ray starts at C.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::error::{HipsError, Result};

use super::cahv;
use super::project::DistortionJacobian;
use super::radial;
use super::unproject::Ray;
use super::CameraModel;

fn not_in_front_of_o(point: &Vector3<f64>, omega: f64) -> HipsError {
    HipsError::NoProjection {
        reason: format!(
            "point ({}, {}, {}) is behind the distortion axis plane: (P−C)·O = {omega} ≤ 0",
            point.x, point.y, point.z
        ),
    }
}

fn beyond_fold(point: &Vector3<f64>, tau: f64, fold: f64) -> HipsError {
    HipsError::NoProjection {
        reason: format!(
            "point ({}, {}, {}) is beyond the CAHVOR distortion fold: tan² of its angle to O \
             is {tau}, the model folds at {fold}",
            point.x, point.y, point.z
        ),
    }
}

/// Distorted vector p′ of `p = P − C` (spec §3.1). `point` is P, for messages only.
#[inline]
pub(crate) fn distort(
    m: &CameraModel,
    p: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<Vector3<f64>> {
    let omega = p.dot(&m.o);
    if !(omega > 0.0) {
        return Err(not_in_front_of_o(point, omega));
    }
    let lam = p - omega * m.o;
    let tau = lam.norm_squared() / (omega * omega);
    let fold = radial::fold_limit_sq(&m.r);
    if !(tau < fold) {
        return Err(beyond_fold(point, tau, fold));
    }
    let mu = m.r[0] + tau * (m.r[1] + tau * m.r[2]);
    Ok(p + mu * lam)
}

/// p′ and its derivatives with respect to p, O and R (spec §7.1).
pub(crate) fn distort_jac(
    m: &CameraModel,
    p: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<DistortionJacobian> {
    let o = &m.o;
    let omega = p.dot(o);
    if !(omega > 0.0) {
        return Err(not_in_front_of_o(point, omega));
    }
    let lam = p - omega * o;
    let tau = lam.norm_squared() / (omega * omega);
    let fold = radial::fold_limit_sq(&m.r);
    if !(tau < fold) {
        return Err(beyond_fold(point, tau, fold));
    }
    let mu = m.r[0] + tau * (m.r[1] + tau * m.r[2]);
    let mu_t = m.r[1] + 2.0 * m.r[2] * tau;
    let dtau_dp = 2.0 * lam / (omega * omega) - 2.0 * tau * o / omega;
    let oot = o * o.transpose();
    let d_p = (1.0 + mu) * Matrix3::identity() - mu * oot + mu_t * lam * dtau_dp.transpose();
    let d_o = -mu * (o * p.transpose() + omega * Matrix3::identity())
        - (2.0 * mu_t / omega) * lam * (lam + tau * p).transpose();
    let d_r = Matrix3::from_columns(&[lam, tau * lam, tau * tau * lam]);
    Ok(DistortionJacobian {
        pp: p + mu * lam,
        d_p,
        d_o,
        d_r,
        d_e: Matrix3::zeros(),
    })
}

/// Ray of pixel q (spec §6.2): origin C, unit direction, and their exact pixel derivatives.
pub(crate) fn unproject(m: &CameraModel, q: &Vector2<f64>) -> Result<Ray> {
    let (r, dr_dq) = cahv::ray(m, q)?;
    let o = &m.o;
    let omega = r.dot(o);
    if !(omega > 0.0) {
        return Err(HipsError::NoUnprojection {
            reason: format!(
                "pixel ({}, {}): its linear ray points behind the distortion axis plane \
                 (r·O = {omega} ≤ 0)",
                q.x, q.y
            ),
        });
    }
    let lam = r - omega * o;
    let rho_d = lam.norm() / omega;
    let tau_d = rho_d * rho_d;
    let (rho, slope) = radial::invert(&m.r, rho_d).map_err(|f| fold_error(q, rho_d, f))?;
    let u = if rho_d > 0.0 {
        rho / rho_d
    } else {
        1.0 / (1.0 + m.r[0])
    };
    let w = omega * o + u * lam;
    let u3 = u * u * u;
    let du_dtau = -(m.r[1] * u3 + 2.0 * m.r[2] * tau_d * u3 * u * u) / slope;
    let dtau_dr = 2.0 * lam / (omega * omega) - 2.0 * tau_d * o / omega;
    let dw_dr = u * Matrix3::identity()
        + (1.0 - u) * o * o.transpose()
        + du_dtau * lam * dtau_dr.transpose();
    let (d, dd_dw) = cahv::unit_jacobian(&w);
    Ok(Ray {
        origin: m.c,
        direction: d,
        d_origin_d_q: nalgebra::Matrix3x2::zeros(),
        d_direction_d_q: dd_dw * dw_dr * dr_dq,
    })
}

pub(crate) fn fold_error(q: &Vector2<f64>, target: f64, f: radial::InvertFailure) -> HipsError {
    let reason = match f {
        radial::InvertFailure::BeyondFold { max_target } => format!(
            "pixel ({}, {}) is beyond the distortion fold: distorted radius {target} exceeds \
             the largest reachable {max_target}",
            q.x, q.y
        ),
        radial::InvertFailure::NoConvergence => format!(
            "pixel ({}, {}): the radial distortion solve did not converge (distorted radius \
             {target})",
            q.x, q.y
        ),
    };
    HipsError::NoUnprojection { reason }
}
