//! Rank and conditioning of a Jacobian with its columns scaled to unit norm (parameters of
//! different units compared fairly): what the bundle fit's choice of identifiable corrections
//! and its reported condition number rest on.

use nalgebra::{DMatrix, DVector};

/// Column-scaled singular values (min, max) and the V row of the weakest direction.
pub(crate) fn scaled_svd(j: &DMatrix<f64>) -> (f64, f64, DVector<f64>) {
    let mut js = j.clone();
    for mut c in js.column_iter_mut() {
        let s = c.norm();
        if s > 0.0 {
            c /= s;
        }
    }
    let svd = js.svd(false, true);
    let sv = svd.singular_values;
    let (mut imin, mut smin, mut smax) = (0, f64::INFINITY, 0.0f64);
    for (i, s) in sv.iter().enumerate() {
        if *s < smin {
            smin = *s;
            imin = i;
        }
        smax = smax.max(*s);
    }
    let dir = svd
        .v_t
        .map(|v| v.row(imin).transpose())
        .unwrap_or_else(|| DVector::zeros(j.ncols()));
    (smin, smax, dir)
}

/// Condition number of the column-scaled Jacobian from its normal matrix: √(λmax / λmin) of
/// D⁻¹ JᵀJ D⁻¹, D = √diag(JᵀJ) (the singular values of J's scaled columns, without an SVD
/// of the m × n matrix).
pub(crate) fn scaled_condition(jtj: &DMatrix<f64>) -> f64 {
    let d: Vec<f64> = (0..jtj.nrows())
        .map(|i| {
            let s = jtj[(i, i)].sqrt();
            if s > 0.0 {
                1.0 / s
            } else {
                1.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(jtj.nrows(), jtj.ncols(), |i, k| jtj[(i, k)] * d[i] * d[k]);
    let ev = scaled.symmetric_eigenvalues();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
        (lo.min(e), hi.max(e))
    });
    if lo > 0.0 {
        (hi / lo).sqrt()
    } else {
        f64::INFINITY
    }
}
