//! The radial-distortion polynomial shared by CAHVOR and CAHVORE (spec §6.2, §6.3, §11 P7).
//!
//! Both models map an undistorted off-axis tangent-like quantity ρ (CAHVOR: tan of the angle to
//! O; CAHVORE: χ) to the distorted one `F(ρ) = ρ·(1 + r0 + r1 ρ² + r2 ρ⁴)`. The model is valid
//! (one-to-one) only where `F′(ρ) = 1 + r0 + 3 r1 ρ² + 5 r2 ρ⁴ > 0`, i.e. for ρ below the
//! first fold. Forward projection refuses points past the fold, and unprojection solves
//! `F(ρ) = target` on the monotonic branch only, so the two stay inverse to each other.

use nalgebra::Vector3;

/// `F(ρ) = ρ (1 + r0 + r1 ρ² + r2 ρ⁴)`, dimensionless.
#[inline]
pub(crate) fn value(r: &Vector3<f64>, rho: f64) -> f64 {
    let t = rho * rho;
    rho * (1.0 + r[0] + t * (r[1] + t * r[2]))
}

/// `F′(ρ) = 1 + r0 + 3 r1 ρ² + 5 r2 ρ⁴`.
#[inline]
pub(crate) fn slope(r: &Vector3<f64>, rho: f64) -> f64 {
    let t = rho * rho;
    1.0 + r[0] + t * (3.0 * r[1] + 5.0 * t * r[2])
}

/// The squared fold radius: the smallest `t = ρ² ≥ 0` with `F′ = 0`, or `+∞` when F is
/// increasing for all ρ. Returns 0 when `1 + r0 ≤ 0` (no valid field at all).
pub(crate) fn fold_limit_sq(r: &Vector3<f64>) -> f64 {
    let k1 = 1.0 + r[0];
    if k1 <= 0.0 {
        return 0.0;
    }
    let b = 3.0 * r[1];
    let a = 5.0 * r[2];
    if a == 0.0 {
        return if b < 0.0 { -k1 / b } else { f64::INFINITY };
    }
    let disc = b * b - 4.0 * a * k1;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let sq = disc.sqrt();
    let qq = -0.5 * (b + if b >= 0.0 { sq } else { -sq });
    let t1 = qq / a;
    let t2 = k1 / qq;
    let mut best = f64::INFINITY;
    for t in [t1, t2] {
        if t > 0.0 && t < best {
            best = t;
        }
    }
    best
}

/// Why [`invert`] failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum InvertFailure {
    /// `target` is at or beyond the largest value F reaches before its fold.
    BeyondFold {
        /// The largest distorted value on the valid branch.
        max_target: f64,
    },
    /// The safeguarded Newton iteration did not converge.
    NoConvergence,
}

/// Solve `F(ρ) = target` (target ≥ 0) on the monotonic branch `0 ≤ ρ < fold`.
/// Returns `(ρ, F′(ρ))`. Safeguarded Newton (bisection fallback), started at ρ = target,
/// iterated to rounding level.
pub(crate) fn invert(r: &Vector3<f64>, target: f64) -> Result<(f64, f64), InvertFailure> {
    let tf = fold_limit_sq(r);
    if tf <= 0.0 {
        return Err(InvertFailure::BeyondFold { max_target: 0.0 });
    }
    if target <= 0.0 {
        return Ok((0.0, slope(r, 0.0)));
    }
    let mut lo = 0.0;
    let mut hi;
    if tf.is_finite() {
        hi = tf.sqrt();
        let fmax = value(r, hi);
        if target >= fmax {
            return Err(InvertFailure::BeyondFold { max_target: fmax });
        }
    } else {
        hi = target / (1.0 + r[0]) + 1.0;
        let mut n = 0;
        while value(r, hi) <= target {
            hi *= 2.0;
            n += 1;
            if n > 200 || !hi.is_finite() {
                return Err(InvertFailure::NoConvergence);
            }
        }
    }
    let mut rho = if target < hi { target } else { 0.5 * (lo + hi) };
    for _ in 0..200 {
        let g = value(r, rho) - target;
        // At rounding level: Newton would only hop between neighbouring floats.
        if g.abs() <= 4.0 * f64::EPSILON * target.max(1.0) {
            let d = slope(r, rho);
            if d > 0.0 {
                return Ok((rho, d));
            }
        }
        if g > 0.0 {
            hi = rho;
        } else if g < 0.0 {
            lo = rho;
        }
        let d = slope(r, rho);
        let newton = rho - g / d;
        // Newton inside the bracket (inclusive, so a converged iterate stays put), else bisect.
        let next = if d > 0.0 && newton >= lo && newton <= hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        let step = (next - rho).abs();
        rho = next;
        if step <= 1e-15 * rho.max(1e-300) || hi - lo <= 4.0 * f64::EPSILON * hi {
            let d = slope(r, rho);
            if d > 0.0 {
                return Ok((rho, d));
            }
            return Err(InvertFailure::NoConvergence);
        }
    }
    Err(InvertFailure::NoConvergence)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fold_of_strong_barrel() {
        // F′ = 1 − 0.9 t: fold at t = 1/0.9.
        let r = Vector3::new(0.0, -0.3, 0.0);
        assert!((fold_limit_sq(&r) - 1.0 / 0.9).abs() < 1e-15);
        assert!(slope(&r, fold_limit_sq(&r).sqrt()).abs() < 1e-12);
        let fmax = value(&r, fold_limit_sq(&r).sqrt());
        assert!(matches!(
            invert(&r, fmax * 1.01),
            Err(InvertFailure::BeyondFold { .. })
        ));
        let (rho, _) = invert(&r, fmax * 0.99).unwrap();
        assert!((value(&r, rho) - fmax * 0.99).abs() < 1e-14);
        assert!(rho * rho < fold_limit_sq(&r));
    }

    #[test]
    fn no_fold_when_monotonic() {
        let r = Vector3::new(0.0, -0.275, 0.0482);
        assert!(fold_limit_sq(&r).is_infinite());
        for target in [0.1, 0.5, 1.0, 3.0] {
            let (rho, d) = invert(&r, target).unwrap();
            assert!((value(&r, rho) - target).abs() < 1e-14 * target.max(1.0));
            assert!(d > 0.0);
            assert!((d - slope(&r, rho)).abs() == 0.0);
        }
    }

    #[test]
    fn converges_where_newton_hops_between_neighbouring_floats() {
        // Found by the round-trip property test: Newton alternated between two floats 7 ULP
        // apart, each step just above the step tolerance, until the iteration limit.
        let r = Vector3::new(0.03093631165115343, -0.1408866343324366, -0.00676403378431);
        let target = 1.0152741898176167;
        let (rho, d) = invert(&r, target).unwrap();
        assert!((value(&r, rho) - target).abs() <= 4.0 * f64::EPSILON * target);
        assert!(d > 0.0 && rho * rho < fold_limit_sq(&r));
    }

    #[test]
    fn invalid_r0_has_no_field() {
        let r = Vector3::new(-1.0, 0.0, 0.0);
        assert_eq!(fold_limit_sq(&r), 0.0);
        assert!(invert(&r, 0.5).is_err());
    }
}
