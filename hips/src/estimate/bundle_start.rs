//! The bundle fit at its start: the problem at the start models and zero corrections, the
//! rank test that chooses the corrections, and the Jacobian there (what the preplan design
//! predicts from).

use nalgebra::DMatrix;

use super::{check_observations, padded, BundleOptions, BundleProblem, KinematicSelection};
use crate::camera::{CameraModel, ModelParams};
use crate::error::{HipsError, Result};
use crate::estimate::corrections::DroppedCorrection;
use crate::estimate::observation::Observation;
use crate::estimate::rank::scaled_svd;
use crate::estimate::tag_corners::match_corners;
use crate::kinematics::Chain;

/// The bundle's Jacobian at the `start` models and zero corrections for `observations`, with
/// the corrections the rank test keeps (returned, indices into `Chain::param_names()`): the
/// rows of the fit's residuals in its order (centres, then a tag's corners when
/// `options.tag_corners`), the columns both cameras' parameters then the corrections. What
/// the preplan design ([`crate::preplan_design`]) predicts from.
pub(crate) fn start_jacobian(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    options: &BundleOptions,
) -> Result<(DMatrix<f64>, Vec<usize>)> {
    check_observations(chain, observations)?;
    let (kin_idx, _) = select_corrections(chain, observations, start, options)?;
    let problem = start_problem(chain, observations, start, options, kin_idx.clone())?;
    Ok((problem.evaluate(true)?.1, kin_idx))
}

/// The problem at the `start` models and zero corrections of `kin_idx`.
fn start_problem<'a>(
    chain: &'a Chain,
    observations: &'a [Observation],
    start: [&CameraModel; 2],
    options: &BundleOptions,
    kin_idx: Vec<usize>,
) -> Result<BundleProblem<'a>> {
    let cams = [
        ModelParams::new(start[0], options.spec)?,
        ModelParams::new(start[1], options.spec)?,
    ];
    let n_cam = [cams[0].len(), cams[1].len()];
    let models = [cams[0].model(), cams[1].model()];
    let mut x0: Vec<f64> = cams[0].values().iter().copied().collect();
    x0.extend(cams[1].values().iter());
    let corners = match_corners(chain, &models, observations, options.tag_corners);
    let x = padded(&x0, kin_idx.len());
    Ok(BundleProblem {
        chain,
        obs: observations,
        cams,
        models,
        kin_idx,
        n_cam,
        x,
        corners,
    })
}

/// The corrections the fit estimates: of the candidates of `options.kinematics`, in their
/// order, those that add rank to the cameras' parameters and the ones kept before them (the
/// column-scaled Jacobian at the start), and those dropped with the reason. Errors: the
/// cameras' parameters alone undetermined, an index past the chain's, an explicit selection
/// that is rank-deficient.
pub(super) fn select_corrections(
    chain: &Chain,
    observations: &[Observation],
    start: [&CameraModel; 2],
    options: &BundleOptions,
) -> Result<(Vec<usize>, Vec<DroppedCorrection>)> {
    check_observations(chain, observations)?;
    let n_kin = chain.param_count();
    let problem = start_problem(chain, observations, start, options, (0..n_kin).collect())?;
    let n_cam = problem.n_cam;
    let (_, j_all) = problem.evaluate(true)?;
    let names = chain.param_names();
    let cam_cols = n_cam[0] + n_cam[1];
    // Rank selection of the kinematic columns.
    let candidates: Vec<usize> = match &options.kinematics {
        KinematicSelection::Auto => (0..n_kin).collect(),
        KinematicSelection::Candidates(c) | KinematicSelection::Exactly(c) => c.clone(),
    };
    if let Some(&bad) = candidates.iter().find(|&&i| i >= n_kin) {
        return Err(HipsError::InvalidSetting {
            what: "bundle kinematic parameter index".into(),
            reason: format!("{bad} ≥ {n_kin} parameters of chain `{}`", chain.name()),
        });
    }
    let mut cols: Vec<usize> = (0..cam_cols).collect();
    let base = j_all.select_columns(&cols);
    let (smin, smax, dir) = scaled_svd(&base);
    if smin <= options.rank_tolerance * smax {
        let worst = dir.iamax();
        return Err(HipsError::DegenerateData {
            reason: format!(
                "bundle fit: the cameras' parameters alone are not determined (scaled singular \
                 values {smin:.3e} / {smax:.3e}, column {worst})"
            ),
        });
    }
    let mut kin_idx = Vec::new();
    let mut dropped = Vec::new();
    for &i in &candidates {
        if kin_idx.contains(&i) {
            continue;
        }
        cols.push(cam_cols + i);
        let (smin, smax, _) = scaled_svd(&j_all.select_columns(&cols));
        if smin > options.rank_tolerance * smax {
            kin_idx.push(i);
        } else {
            cols.pop();
            if matches!(options.kinematics, KinematicSelection::Exactly(_)) {
                return Err(HipsError::DegenerateData {
                    reason: format!(
                        "bundle fit: kinematic parameter `{}` is not identifiable with the \
                         cameras' parameters and the others chosen",
                        names[i]
                    ),
                });
            }
            dropped.push(DroppedCorrection {
                name: names[i].clone(),
                reason: format!(
                    "not identifiable from these observations with the cameras' parameters \
                     and the corrections kept before it (scaled singular values {smin:.2e} / \
                     {smax:.2e} ≤ tolerance {:.0e})",
                    options.rank_tolerance
                ),
            });
        }
    }
    Ok((kin_idx, dropped))
}
