//! Backlash characterisation: the analysis behind `hips backlash`.
//!
//! Each joint is brought to a set of angles from both directions while the others hold (the
//! run: [`crate::backlash_run`]; where and how often: [`crate::backlash_plan`]). A dead band of
//! width b makes the link stop b/2 short of the goal on each side, so the link approached from
//! above sits b further along the joint's rotation than the link approached from below, while
//! an encoder on the motor side of the play does not see it.
//!
//! At each stop the fiducial's feature points — a tag's four corners, or a blob's centre — are
//! triangulated through the HIPS camera models into world points `p_i` (m) with covariances
//! `C_i` (m²). A rotation δθ of the joint about its axis (unit `z` through `o`, nominal
//! kinematics at the read joint angles) moves each point by `d_i δθ`, `d_i = z × (p_i − o)`
//! (m/rad). The two stops of a pair (same goal, both approaches) then give the camera
//! hysteresis by weighted least squares over the points:
//!
//! ```text
//! Δθ_cam = Σ d_iᵀ W_i (p_i,down − p_i,up) / Σ d_iᵀ W_i d_i,   W_i = (C_i,up + C_i,down)⁻¹
//! σ²(Δθ_cam) = 1 / Σ d_iᵀ W_i d_i
//! ```
//!
//! This uses the fiducial's pose and its position together: the corners' motion relative to
//! each other is the tag's rotation, their common motion its translation, each weighted by how
//! well the stereo pair resolves it. A joint whose axis passes through the tag (a wrist roll)
//! is still measured, through the corners' lever of half the tag's side. Model and kinematic
//! errors are the same at both stops of a pair and drop out of the difference.
//!
//! The nominal axis and lever are only as right as the kinematics and the models: a link 5 %
//! longer than nominal makes every camera angle 5 % short. The joint's own motion is the ruler:
//! stops of one approach at different test angles differ by a known encoder rotation, so the
//! cameras' rotation per encoder rotation (the camera scale, by regression through the origin)
//! is measured, and every camera angle is divided by it.
//!
//! Per pair the backlash not seen by the encoder is `b_i = Δθ_cam − (enc_down − enc_up)`. The
//! joint's estimate is the inverse-variance weighted mean of the `b_i`, with σ the larger of
//! the propagated σ and the standard error from the pairs' spread. A joint whose σ exceeds the
//! run's limit is reported as not observable, with the reason, instead of as a number; a
//! clearly negative estimate is a finding about the data, not a backlash.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

/// The direction a stop was approached from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Approach {
    /// From below: the joint moved in +angle to reach the goal.
    Up,
    /// From above: the joint moved in −angle to reach the goal.
    Down,
}

/// One triangulated feature point of the fiducial at a stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredPoint {
    /// The point (world frame of the nominal kinematics, m).
    pub position_m: Vector3<f64>,
    /// Its covariance (m²), from the pixel noise of the mean over the stop's captures.
    pub covariance_m2: Matrix3<f64>,
    /// How the point moves with the joint under test (m/rad): `z × (p − o)` about the joint's
    /// nominal axis, or the nominal FK derivative for a centre without a chain.
    pub velocity_m_per_rad: Vector3<f64>,
}

/// One stop of a characterisation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BacklashStop {
    /// The joint under test (chain index).
    pub joint: usize,
    /// The commanded angle (rad).
    pub goal_rad: f64,
    /// The direction of approach.
    pub approach: Approach,
    /// The encoder's angle at rest (rad).
    pub encoder_rad: f64,
    /// The angle measured through the cameras from the fiducial's centre (rad), the joint's
    /// angle whose nominal FK comes closest to the triangulated centre; `None` when the
    /// fiducial was not seen. Absolute, so it carries the models' bias: for the plot.
    pub measured_rad: Option<f64>,
    /// 1σ of `measured_rad` from the triangulation covariance (rad), when known.
    #[serde(default)]
    pub measured_sigma_rad: Option<f64>,
    /// The fiducial's triangulated feature points (a tag's corners in the tracker's order, or
    /// the centre); empty when not seen, or for stops recorded before points were kept.
    #[serde(default)]
    pub points: Vec<MeasuredPoint>,
}

/// Why a joint's backlash could not be measured with this set-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unobservable {
    /// The fiducial was not seen from both directions at enough test angles.
    View,
    /// The fiducial sits too close to the joint's axis for its motion to show.
    Lever,
    /// Only the tag's own rotation shows the joint, and the tag is too small for it.
    TagSize,
}

/// What the run found for one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum BacklashStatus {
    /// `backlash_deg` ± `backlash_sigma_deg` is the joint's backlash.
    Measured,
    /// The σ is above the limit: no number is reported.
    NotObservable {
        /// The main reason.
        reason: Unobservable,
        /// The reason in words, with the numbers behind it.
        detail: String,
    },
    /// The cameras saw clearly less hysteresis than the encoder: a finding about the data
    /// (encoder noise or a moving hold pose), not a backlash value.
    Negative {
        /// The finding in words.
        detail: String,
    },
}

/// The backlash estimate of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointBacklash {
    /// The joint (chain index).
    pub joint: usize,
    /// Whether `backlash_deg` is a measurement (see [`BacklashStatus`]).
    pub status: BacklashStatus,
    /// Backlash not seen by the encoder (deg): the estimate, whatever the status.
    pub backlash_deg: f64,
    /// 1σ of `backlash_deg` (deg): the larger of `spread_sigma_deg` and
    /// `propagated_sigma_deg` (whichever is known); NaN when neither is.
    pub backlash_sigma_deg: f64,
    /// Standard error of the weighted mean from the pairs' spread (deg); NaN with one pair.
    pub spread_sigma_deg: f64,
    /// σ of the weighted mean propagated from the points' covariances (deg); NaN when a pair
    /// has none.
    pub propagated_sigma_deg: f64,
    /// Hysteresis seen by the cameras alone (deg).
    pub camera_hysteresis_deg: f64,
    /// Hysteresis seen by the encoder alone (deg).
    pub encoder_hysteresis_deg: f64,
    /// Number of angles with both approaches measured.
    pub pairs: usize,
    /// Per-pair values: (goal in deg, b_i in deg).
    pub per_angle_deg: Vec<(f64, f64)>,
    /// Median distance of the fiducial's centre from the joint's axis over the stops (m, the
    /// centre's motion per radian of the joint); NaN when no point was kept.
    pub fiducial_lever_m: f64,
    /// The cameras' rotation per encoder rotation over the test angles (1 for exact models
    /// and kinematics), by which every camera angle was divided; NaN with a single test angle
    /// (then 1 is used).
    pub camera_scale: f64,
    /// The backlash at the tool point (mm) over the rig's working volume, when the caller
    /// knows the tool's lever ([`JointBacklash::with_tool_lever`]).
    #[serde(default)]
    pub at_tool_mm: Option<f64>,
    /// 1σ of `at_tool_mm` (mm).
    #[serde(default)]
    pub at_tool_sigma_mm: Option<f64>,
}

impl JointBacklash {
    /// Fill in the backlash at the tool for a tool point `lever_m` (m) from the joint's axis.
    pub fn with_tool_lever(mut self, lever_m: f64) -> Self {
        if lever_m.is_finite() && lever_m >= 0.0 {
            self.at_tool_mm = Some(self.backlash_deg.to_radians() * lever_m * 1e3);
            self.at_tool_sigma_mm = Some(self.backlash_sigma_deg.to_radians() * lever_m * 1e3);
        }
        self
    }
}

/// Settings of the analysis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnalysisOptions {
    /// Above this σ (deg) a joint is reported as not observable.
    pub max_sigma_deg: f64,
    /// Pairs needed for a result, as a fraction of the test angles planned (0–1).
    pub min_pair_fraction: f64,
    /// Test angles planned per joint (for `min_pair_fraction`).
    pub angles_planned: usize,
    /// Fiducials closer to the axis than this (m) are "lever" (or "tag size") limited.
    pub min_lever_m: f64,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            max_sigma_deg: 0.1,
            min_pair_fraction: 0.5,
            angles_planned: 0,
            min_lever_m: 0.03,
        }
    }
}

/// The joint's rotation from stop `from` to stop `to` as the cameras see it (rad) and its
/// variance (rad²) from the points, `None` when the two stops do not carry the same points or
/// the points do not move with the joint.
fn delta_from_points(from: &BacklashStop, to: &BacklashStop) -> Option<(f64, f64)> {
    if from.points.is_empty() || from.points.len() != to.points.len() {
        return None;
    }
    let mut info = 0.0;
    let mut num = 0.0;
    for (a, b) in from.points.iter().zip(&to.points) {
        let w = (a.covariance_m2 + b.covariance_m2).try_inverse()?;
        let d = 0.5 * (a.velocity_m_per_rad + b.velocity_m_per_rad);
        let wd = w * d;
        info += d.dot(&wd);
        num += wd.dot(&(b.position_m - a.position_m));
    }
    // For a pure rotation the least-squares value along the mean tangent is 2·tan(Δθ/2):
    // undo it, so a large hysteresis is not overstated (1e-5 relative at 1°).
    (info.is_finite() && info > 0.0).then(|| (2.0 * (0.5 * num / info).atan(), 1.0 / info))
}

/// The same from the centre angles alone.
fn delta_from_angles(from: &BacklashStop, to: &BacklashStop) -> Option<(f64, f64)> {
    let (mu, md) = (from.measured_rad?, to.measured_rad?);
    let var = match (from.measured_sigma_rad, to.measured_sigma_rad) {
        (Some(a), Some(b)) => a * a + b * b,
        _ => f64::NAN,
    };
    Some((md - mu, var))
}

fn camera_delta(from: &BacklashStop, to: &BacklashStop) -> Option<(f64, f64)> {
    delta_from_points(from, to).or_else(|| delta_from_angles(from, to))
}

/// The cameras' rotation per encoder rotation (1 for exact models and kinematics) and its σ,
/// from stops of the same approach at different angles: the joint's own motion is the ruler
/// that removes the scale error a wrong lever (link lengths) or camera model puts on every
/// camera angle. `None` with fewer than two angles (σ NaN with a single angle pair).
fn camera_scale(of_joint: &[&BacklashStop]) -> Option<(f64, f64)> {
    let mut xy = Vec::new();
    for approach in [Approach::Up, Approach::Down] {
        let same: Vec<&&BacklashStop> =
            of_joint.iter().filter(|s| s.approach == approach).collect();
        for (k, a) in same.iter().enumerate() {
            for b in &same[k + 1..] {
                let enc = b.encoder_rad - a.encoder_rad;
                // Far enough apart that the backlash and the noise are small beside it.
                if enc.abs() < 1e-2 {
                    continue;
                }
                if let Some((cam, _)) = camera_delta(a, b) {
                    xy.push((enc, cam));
                }
            }
        }
    }
    if xy.is_empty() {
        return None;
    }
    let sxx: f64 = xy.iter().map(|(x, _)| x * x).sum();
    let s = xy.iter().map(|(x, y)| x * y).sum::<f64>() / sxx;
    let sigma = if xy.len() > 1 {
        let rss: f64 = xy.iter().map(|(x, y)| (y - s * x).powi(2)).sum();
        (rss / (xy.len() as f64 - 1.0) / sxx).sqrt()
    } else {
        f64::NAN
    };
    (s.is_finite() && s > 0.0).then_some((s, sigma))
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Estimate the backlash of every joint found in `stops`. A joint without a single angle
/// measured from both directions is reported as not observable (view).
pub fn analyse(stops: &[BacklashStop], options: &AnalysisOptions) -> Result<Vec<JointBacklash>> {
    let mut joints: Vec<usize> = stops.iter().map(|s| s.joint).collect();
    joints.sort_unstable();
    joints.dedup();
    joints
        .into_iter()
        .map(|j| analyse_joint(j, stops, options))
        .collect()
}

fn analyse_joint(
    j: usize,
    stops: &[BacklashStop],
    options: &AnalysisOptions,
) -> Result<JointBacklash> {
    let of_joint: Vec<&BacklashStop> = stops.iter().filter(|s| s.joint == j).collect();
    let measured_scale = camera_scale(&of_joint);
    let (scale, scale_sigma) = measured_scale.unwrap_or((1.0, f64::NAN));
    // (goal deg, b_i rad, var rad², Δθ_cam rad, Δθ_enc rad)
    let mut pairs: Vec<(f64, f64, f64, f64, f64)> = Vec::new();
    let mut used = vec![false; of_joint.len()];
    for (ui, up) in of_joint.iter().enumerate() {
        if up.approach != Approach::Up || used[ui] {
            continue;
        }
        // Pair with the first unused down stop at the same goal (goals compared to 1e-9 rad),
        // so repeated passes over the same angle make pairs of their own.
        let Some(di) = of_joint.iter().enumerate().position(|(k, s)| {
            !used[k] && s.approach == Approach::Down && (s.goal_rad - up.goal_rad).abs() < 1e-9
        }) else {
            continue;
        };
        used[ui] = true;
        used[di] = true;
        let down = of_joint[di];
        let Some((cam, var)) = camera_delta(up, down) else {
            continue;
        };
        let (cam, var) = (cam / scale, var / (scale * scale));
        let enc = down.encoder_rad - up.encoder_rad;
        for (what, v) in [("camera", cam), ("encoder", enc)] {
            if !v.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("joint {j} {what} hysteresis at goal {} rad", up.goal_rad),
                    value: v,
                });
            }
        }
        pairs.push((up.goal_rad.to_degrees(), cam - enc, var, cam, enc));
    }
    let lever = median(
        of_joint
            .iter()
            .filter(|s| !s.points.is_empty())
            .map(|s| {
                let n = s.points.len() as f64;
                (s.points
                    .iter()
                    .map(|p| p.velocity_m_per_rad)
                    .sum::<Vector3<f64>>()
                    / n)
                    .norm()
            })
            .collect(),
    );
    let tag_radius = median(
        of_joint
            .iter()
            .filter(|s| s.points.len() > 1)
            .map(|s| {
                let n = s.points.len() as f64;
                let c = s.points.iter().map(|p| p.position_m).sum::<Vector3<f64>>() / n;
                s.points
                    .iter()
                    .map(|p| (p.position_m - c).norm())
                    .sum::<f64>()
                    / n
            })
            .collect(),
    );
    let planned = options.angles_planned.max(1);
    if pairs.is_empty() {
        return Ok(JointBacklash {
            joint: j,
            status: BacklashStatus::NotObservable {
                reason: Unobservable::View,
                detail: format!(
                    "the fiducial was not seen from both directions at any of the {planned} test \
                     angles: choose a hold pose where both cameras see it"
                ),
            },
            backlash_deg: f64::NAN,
            backlash_sigma_deg: f64::NAN,
            spread_sigma_deg: f64::NAN,
            propagated_sigma_deg: f64::NAN,
            camera_hysteresis_deg: f64::NAN,
            encoder_hysteresis_deg: f64::NAN,
            pairs: 0,
            per_angle_deg: Vec::new(),
            fiducial_lever_m: lever,
            camera_scale: f64::NAN,
            at_tool_mm: None,
            at_tool_sigma_mm: None,
        });
    }
    let weighted = pairs.iter().all(|p| p.2.is_finite() && p.2 > 0.0);
    let w: Vec<f64> = pairs
        .iter()
        .map(|p| if weighted { 1.0 / p.2 } else { 1.0 })
        .collect();
    let sw: f64 = w.iter().sum();
    let mean = |f: fn(&(f64, f64, f64, f64, f64)) -> f64| {
        pairs.iter().zip(&w).map(|(p, w)| w * f(p)).sum::<f64>() / sw
    };
    let b = mean(|p| p.1);
    let n = pairs.len() as f64;
    let spread = if pairs.len() > 1 {
        let ss: f64 = pairs
            .iter()
            .zip(&w)
            .map(|(p, w)| w * (p.1 - b).powi(2))
            .sum();
        (ss / ((n - 1.0) * sw)).sqrt()
    } else {
        f64::NAN
    };
    let propagated = if weighted {
        (1.0 / sw).sqrt()
    } else {
        f64::NAN
    };
    // f64::max ignores a NaN operand; both NaN stays NaN. The scale's own σ adds b·σ_s/s.
    let scale_part = if scale_sigma.is_finite() {
        b * scale_sigma / scale
    } else {
        0.0
    };
    let sigma = spread.max(propagated).hypot(scale_part).to_degrees();
    let b_deg = b.to_degrees();
    let status = status_of(
        j,
        b_deg,
        sigma,
        pairs.len(),
        planned,
        lever,
        tag_radius,
        options,
    );
    Ok(JointBacklash {
        joint: j,
        status,
        backlash_deg: b_deg,
        backlash_sigma_deg: sigma,
        spread_sigma_deg: spread.to_degrees(),
        propagated_sigma_deg: propagated.to_degrees(),
        camera_hysteresis_deg: mean(|p| p.3).to_degrees(),
        encoder_hysteresis_deg: mean(|p| p.4).to_degrees(),
        pairs: pairs.len(),
        per_angle_deg: pairs.iter().map(|p| (p.0, p.1.to_degrees())).collect(),
        fiducial_lever_m: lever,
        camera_scale: measured_scale.map_or(f64::NAN, |m| m.0),
        at_tool_mm: None,
        at_tool_sigma_mm: None,
    })
}

#[allow(clippy::too_many_arguments)]
fn status_of(
    j: usize,
    b_deg: f64,
    sigma_deg: f64,
    pairs: usize,
    planned: usize,
    lever_m: f64,
    tag_radius_m: f64,
    options: &AnalysisOptions,
) -> BacklashStatus {
    let seen_fraction = pairs as f64 / planned as f64;
    let noisy = sigma_deg.is_nan() || sigma_deg > options.max_sigma_deg;
    if seen_fraction < options.min_pair_fraction {
        return BacklashStatus::NotObservable {
            reason: Unobservable::View,
            detail: format!(
                "the fiducial was seen from both directions at only {pairs} of {planned} test \
                 angles: choose a hold pose where both cameras see it over the whole test range"
            ),
        };
    }
    if noisy {
        let (reason, why) = if lever_m < options.min_lever_m && tag_radius_m.is_finite() {
            (
                Unobservable::TagSize,
                format!(
                    "the fiducial sits {:.0} mm from the joint's axis, so only the tag's own \
                     rotation shows the joint, over its corners' {:.0} mm: a larger tag, or one \
                     mounted off the axis",
                    lever_m * 1e3,
                    tag_radius_m * 1e3
                ),
            )
        } else if lever_m < options.min_lever_m || !lever_m.is_finite() {
            (
                Unobservable::Lever,
                format!(
                    "the fiducial sits {:.0} mm from the joint's axis: mount it farther out",
                    lever_m * 1e3
                ),
            )
        } else {
            (
                Unobservable::View,
                format!(
                    "the fiducial moves {:.0} mm per radian but the cameras resolve that motion \
                     poorly from here (mostly along their line of sight, or far away): another \
                     hold pose, more captures, or a wider camera baseline",
                    lever_m * 1e3
                ),
            )
        };
        return BacklashStatus::NotObservable {
            reason,
            detail: format!(
                "joint {j}: σ {sigma_deg:.3}° is above the {:.3}° limit; {why}",
                options.max_sigma_deg
            ),
        };
    }
    if b_deg + 2.0 * sigma_deg < 0.0 {
        return BacklashStatus::Negative {
            detail: format!(
                "joint {j}: the cameras saw {:.3}° ± {sigma_deg:.3}° less hysteresis than the \
                 encoder — a dead band cannot be negative, so the hold pose moved between the \
                 two approaches (a joint under test that drags another, or a loose mount), or \
                 the encoder reads past the play",
                -b_deg
            ),
        };
    }
    BacklashStatus::Measured
}

#[cfg(test)]
#[path = "backlash_tests.rs"]
mod tests;
