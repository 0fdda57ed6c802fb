//! CAHVORE (Gennery 2006, JPL `cmod_cahvore` types 1/2/3): CAHVOR radial distortion in the
//! linearised angle χ(θ) of the linearity family, plus entrance-pupil motion E (spec §4, §6.3,
//! §7.2). With E ≠ 0 the model is noncentral: each pixel's ray has its own origin on the O axis.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix3, Matrix3x2, Vector2, Vector3};

use crate::error::{HipsError, Result};

use super::cahv;
use super::cahvor::fold_error;
use super::project::DistortionJacobian;
use super::radial;
use super::unproject::Ray;
use super::CameraModel;

/// Newton on θ stops when the step is below this (rad), as in JPL cmod and mrcal.
const THETA_TOL: f64 = 1e-8;
/// At most this many Newton steps on θ (JPL/mrcal value).
const MAX_ITER: usize = 100;
/// Below this angle (rad) from O the point is treated as on-axis (`p′ = p`), as in JPL.
const SMALL_ANGLE: f64 = 1e-8;
/// |L| at or below this is the equidistant case L = 0, as in JPL.
const L_ZERO: f64 = 1e-15;

/// χ(θ) and dχ/dθ for linearity L (spec §4.2).
#[inline]
pub(crate) fn chi(l: f64, theta: f64) -> (f64, f64) {
    if l > L_ZERO {
        let t = (l * theta).tan();
        let c = (l * theta).cos();
        (t / l, 1.0 / (c * c))
    } else if l < -L_ZERO {
        ((l * theta).sin() / l, (l * theta).cos())
    } else {
        (theta, 1.0)
    }
}

/// `(θ/sin θ − 1)` and its θ-derivative, accurate near θ = 0.
#[inline]
fn pupil_factor(theta: f64) -> (f64, f64) {
    if theta.abs() < 1e-4 {
        let t2 = theta * theta;
        (
            t2 / 6.0 + 7.0 * t2 * t2 / 360.0,
            theta / 3.0 + 7.0 * t2 * theta / 90.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        (theta / s - 1.0, (s - theta * c) / (s * s))
    }
}

fn no_projection(point: &Vector3<f64>, what: String) -> HipsError {
    HipsError::NoProjection {
        reason: format!("point ({}, {}, {}): {what}", point.x, point.y, point.z),
    }
}

/// Solve f(θ) = ζ sin θ − l cos θ − (θ − sin θ) ε(θ) = 0 (spec §4.1). Returns (θ, υ = f′(θ)).
fn solve_theta(e: &Vector3<f64>, zeta: f64, l: f64, point: &Vector3<f64>) -> Result<(f64, f64)> {
    let mut theta = l.atan2(zeta);
    let mut converged = false;
    for _ in 0..MAX_ITER {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        let eps = e[0] + t2 * (e[1] + t2 * e[2]);
        let deps = theta * (2.0 * e[1] + 4.0 * e[2] * t2);
        let f = zeta * s - l * c - (theta - s) * eps;
        let up = zeta * c + l * s - (1.0 - c) * eps - (theta - s) * deps;
        let step = f / up;
        if !step.is_finite() {
            return Err(no_projection(
                point,
                format!("CAHVORE angle solve broke down at θ = {theta} (f′ = {up})"),
            ));
        }
        theta -= step;
        if step.abs() < THETA_TOL {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(no_projection(
            point,
            format!("CAHVORE angle solve did not converge in {MAX_ITER} iterations (θ = {theta})"),
        ));
    }
    let (s, c) = theta.sin_cos();
    let t2 = theta * theta;
    let eps = e[0] + t2 * (e[1] + t2 * e[2]);
    let deps = theta * (2.0 * e[1] + 4.0 * e[2] * t2);
    let up = zeta * c + l * s - (1.0 - c) * eps - (theta - s) * deps;
    if !(up > 0.0) {
        return Err(no_projection(
            point,
            format!(
                "CAHVORE angle equation is degenerate at θ = {theta} (f′ = {up} ≤ 0): point too \
                 close to the lens for the pupil motion E"
            ),
        ));
    }
    Ok((theta, up))
}

struct Forward {
    zeta: f64,
    lam: Vector3<f64>,
    l: f64,
    theta: f64,
    upsilon: f64,
    chi: f64,
    dchi: f64,
    mu: f64,
}

/// Everything up to the distorted vector; `None` in `chi` means the on-axis shortcut.
fn forward(
    m: &CameraModel,
    lin: f64,
    p: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<Option<Forward>> {
    let zeta = p.dot(&m.o);
    let lam = p - zeta * m.o;
    let l = lam.norm();
    let (theta, upsilon) = solve_theta(&m.e, zeta, l, point)?;
    if theta * lin.abs() > FRAC_PI_2 {
        return Err(no_projection(
            point,
            format!(
                "outside the CAHVORE field: θ = {theta} rad from O, limit π/(2|L|) with L = {lin}"
            ),
        ));
    }
    if theta >= PI {
        return Err(no_projection(
            point,
            format!("outside the CAHVORE field: θ = {theta} rad ≥ π from O"),
        ));
    }
    if theta < SMALL_ANGLE {
        return Ok(None);
    }
    let (chi, dchi) = chi(lin, theta);
    let fold = radial::fold_limit_sq(&m.r);
    let chi2 = chi * chi;
    if !(chi2 < fold) {
        return Err(no_projection(
            point,
            format!("beyond the CAHVORE distortion fold: χ² = {chi2}, the model folds at {fold}"),
        ));
    }
    let mu = m.r[0] + chi2 * (m.r[1] + chi2 * m.r[2]);
    Ok(Some(Forward {
        zeta,
        lam,
        l,
        theta,
        upsilon,
        chi,
        dchi,
        mu,
    }))
}

/// Distorted vector p′ of `p = P − C` (spec §4.1). `point` is P, for messages only.
pub(crate) fn distort(
    m: &CameraModel,
    lin: f64,
    p: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<Vector3<f64>> {
    Ok(match forward(m, lin, p, point)? {
        None => *p,
        Some(f) => (f.l / f.chi) * m.o + (1.0 + f.mu) * f.lam,
    })
}

/// p′ and its derivatives with respect to p, O, R and E (spec §7.2, implicit-function theorem
/// on f(θ) = 0). On the axis (θ < 1e-8) the derivatives are the limits θ → 0.
pub(crate) fn distort_jac(
    m: &CameraModel,
    lin: f64,
    p: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Result<DistortionJacobian> {
    let o = &m.o;
    let id = Matrix3::identity();
    let oot = o * o.transpose();
    let Some(f) = forward(m, lin, p, point)? else {
        let zeta = p.dot(o);
        let lam = p - zeta * o;
        let r0 = m.r[0];
        return Ok(DistortionJacobian {
            pp: *p,
            d_p: oot + (1.0 + r0) * (id - oot),
            d_o: -r0 * (o * p.transpose() + zeta * id),
            d_r: Matrix3::from_columns(&[lam, Vector3::zeros(), Vector3::zeros()]),
            d_e: Matrix3::zeros(),
        });
    };
    let (s, c) = f.theta.sin_cos();
    let dth_dzeta = -s / f.upsilon;
    let dth_dl = c / f.upsilon;
    let t2 = f.theta * f.theta;
    let w = (f.theta - s) / f.upsilon;
    let dth_de = Vector3::new(w, w * t2, w * t2 * t2);
    let chi2 = f.chi * f.chi;
    let mu_chi = 2.0 * m.r[1] * f.chi + 4.0 * m.r[2] * chi2 * f.chi;
    let lhat = f.lam / f.l;
    let dpp_dchi = -(f.l / chi2) * o + mu_chi * f.lam;
    let dchi_dp = f.dchi * (dth_dzeta * o + dth_dl * lhat);
    let d_p =
        (1.0 + f.mu) * (id - oot) + (o / f.chi) * lhat.transpose() + dpp_dchi * dchi_dp.transpose();
    let d_r = Matrix3::from_columns(&[f.lam, chi2 * f.lam, chi2 * chi2 * f.lam]);
    let d_e = dpp_dchi * (f.dchi * dth_de).transpose();
    let dlam_do = -(o * p.transpose() + f.zeta * id);
    let dl_do = lhat.transpose() * dlam_do;
    let d_o = (f.l / f.chi) * id
        + (1.0 + f.mu) * dlam_do
        + (o / f.chi) * dl_do
        + dpp_dchi * (f.dchi * (dth_dzeta * p.transpose() + dth_dl * dl_do));
    Ok(DistortionJacobian {
        pp: (f.l / f.chi) * o + (1.0 + f.mu) * f.lam,
        d_p,
        d_o,
        d_r,
        d_e,
    })
}

/// Ray of pixel q (spec §6.3): pixel-dependent origin `C + s(θ)·O` on the O axis, unit
/// direction, and their exact pixel derivatives.
pub(crate) fn unproject(m: &CameraModel, lin: f64, q: &Vector2<f64>) -> Result<Ray> {
    let (r, dr_dq) = cahv::ray(m, q)?;
    let o = &m.o;
    let zeta = r.dot(o);
    if !(zeta > 0.0) {
        return Err(HipsError::NoUnprojection {
            reason: format!(
                "pixel ({}, {}): its linear ray points behind the distortion axis plane \
                 (r·O = {zeta} ≤ 0)",
                q.x, q.y
            ),
        });
    }
    let lam = r - zeta * o;
    let n = lam.norm();
    let chi_d = n / zeta;
    let id = Matrix3::identity();
    if chi_d < SMALL_ANGLE {
        let dd_dr = (id - o * o.transpose()) / ((1.0 + m.r[0]) * zeta);
        return Ok(Ray {
            origin: m.c,
            direction: *o,
            d_origin_d_q: Matrix3x2::zeros(),
            d_direction_d_q: dd_dr * dr_dq,
        });
    }
    let (chi, slope) = radial::invert(&m.r, chi_d).map_err(|f| fold_error(q, chi_d, f))?;
    let (theta, dth_dchi) = if lin > L_ZERO {
        let lc = lin * chi;
        ((lc).atan() / lin, 1.0 / (1.0 + lc * lc))
    } else if lin < -L_ZERO {
        let lc = lin * chi;
        if !(lc.abs() < 1.0) {
            return Err(HipsError::NoUnprojection {
                reason: format!(
                    "pixel ({}, {}) is outside the CAHVORE field: |L·χ| = {} ≥ 1 (L = {lin})",
                    q.x,
                    q.y,
                    lc.abs()
                ),
            });
        }
        (lc.asin() / lin, 1.0 / (1.0 - lc * lc).sqrt())
    } else {
        (chi, 1.0)
    };
    if !(theta < PI) {
        return Err(HipsError::NoUnprojection {
            reason: format!(
                "pixel ({}, {}) is outside the CAHVORE field: θ = {theta} rad ≥ π from O",
                q.x, q.y
            ),
        });
    }
    let (s, c) = theta.sin_cos();
    let t2 = theta * theta;
    let eps = m.e[0] + t2 * (m.e[1] + t2 * m.e[2]);
    let deps = theta * (2.0 * m.e[1] + 4.0 * m.e[2] * t2);
    let (pf, dpf) = pupil_factor(theta);
    let shift = pf * eps;
    let dshift = dpf * eps + pf * deps;
    let lhat = lam / n;
    let dchid_dr = lhat / zeta - (n / (zeta * zeta)) * o;
    let dth_dr = (dth_dchi / slope) * dchid_dr;
    let dlhat_dr = (id - lhat * lhat.transpose()) * (id - o * o.transpose()) / n;
    let dd_dr = (c * lhat - s * o) * dth_dr.transpose() + s * dlhat_dr;
    Ok(Ray {
        origin: m.c + shift * o,
        direction: s * lhat + c * o,
        d_origin_d_q: (dshift * o) * (dth_dr.transpose() * dr_dq),
        d_direction_d_q: dd_dr * dr_dq,
    })
}
