//! The backlash characterisation run behind `hips backlash`, written once over the hardware
//! traits (through a [`HipsLoop`] that holds the arm, cameras, tracker, nominal kinematics and
//! the HIPS camera models).
//!
//! Each joint under test is brought to a set of angles from both directions while the others
//! hold: for every test angle θ it goes to θ − overshoot then to θ (approach from below,
//! [`Approach::Up`]), and to θ + overshoot then to θ ([`Approach::Down`]). At each stop the
//! encoders are read (the arm's reading at rest) and the fiducial is measured with the cameras:
//! its pixels are triangulated through the HIPS models into a 3-D point (world frame of the
//! nominal kinematics, m) with its covariance from the pixel noise, and turned into the
//! *measured* joint angle, the angle about the joint's axis whose nominal forward kinematics
//! (other joints at their read values) comes closest to that point. The stops go to
//! [`crate::backlash::analyse`].
//!
//! Why the model errors cancel: the two stops of a pair differ only by where the play left the
//! link, so any bias of the models or of the nominal kinematics is the same in both and drops
//! out of the up/down difference.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::backlash::{analyse, Approach, BacklashStop, JointBacklash};
use crate::camera::triangulate::{triangulate, TriangulationMethod};
use crate::error::{HipsError, Result};
use crate::hardware::{Arm, FiducialTracker, StereoCamera};
use crate::hips_loop::HipsLoop;
use crate::planner::Kinematics;

/// What to measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BacklashPlan {
    /// Joints to test (chain indices), in order.
    pub joints: Vec<usize>,
    /// The pose the other joints hold while one is tested (rad, one value per joint); each
    /// joint's test angles are centred on its value here.
    pub hold_rad: Vec<f64>,
    /// Test angles as offsets from the joint's hold angle (rad).
    pub offsets_rad: Vec<f64>,
    /// How far past the test angle the joint goes before coming back to it (rad, > 0); must
    /// exceed the backlash to take up the play.
    pub overshoot_rad: f64,
    /// σ of a fiducial detection (px), propagated through the triangulation.
    pub pixel_sigma_px: f64,
    /// Captures averaged at each stop (≥ 1): the detection noise of the mean falls as 1/√n.
    pub captures_per_stop: usize,
}

/// The outcome of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BacklashRun {
    /// Every stop, in the order measured.
    pub stops: Vec<BacklashStop>,
    /// Per-joint estimates (see [`crate::backlash`]).
    pub joints: Vec<JointBacklash>,
    /// Stops where the fiducial was not seen in both images (no measured angle).
    pub misses: usize,
}

impl BacklashPlan {
    fn validate(&self, dof: usize) -> Result<()> {
        let bad = |what: &str, reason: String| HipsError::InvalidSetting {
            what: format!("backlash plan {what}"),
            reason,
        };
        if self.hold_rad.len() != dof {
            return Err(bad(
                "hold pose",
                format!("{} values for an arm of {dof} joints", self.hold_rad.len()),
            ));
        }
        if let Some((i, v)) = self
            .hold_rad
            .iter()
            .chain(&self.offsets_rad)
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(HipsError::NotFinite {
                what: format!("backlash plan angle {i} (hold pose, then offsets)"),
                value: *v,
            });
        }
        if self.joints.is_empty() {
            return Err(bad("joints", "no joint to test".into()));
        }
        if let Some(j) = self.joints.iter().find(|j| **j >= dof) {
            return Err(bad(
                "joints",
                format!("joint {j} does not exist (the arm has joints 0..{dof})"),
            ));
        }
        if self.captures_per_stop == 0 {
            return Err(bad("captures per stop", "must be ≥ 1".into()));
        }
        if self.offsets_rad.is_empty() {
            return Err(bad("angles", "no test angle".into()));
        }
        if !(self.overshoot_rad.is_finite() && self.overshoot_rad > 0.0) {
            return Err(bad(
                "overshoot",
                format!("{} rad must be positive", self.overshoot_rad),
            ));
        }
        if !(self.pixel_sigma_px.is_finite() && self.pixel_sigma_px > 0.0) {
            return Err(bad(
                "pixel sigma",
                format!("{} px must be positive", self.pixel_sigma_px),
            ));
        }
        Ok(())
    }
}

/// The angle of `joint` (rad) whose nominal fiducial position, with the other joints at
/// `joints_rad`, is closest to `point_m` (world, m), and its σ (rad) for a point covariance
/// `covariance_m2` (m²). Gauss–Newton from the joint's value in `joints_rad`. An error when
/// the fiducial does not move with the joint (it sits on the axis).
pub fn measured_joint_angle<K: Kinematics>(
    kinematics: &K,
    joints_rad: &[f64],
    joint: usize,
    point_m: &Vector3<f64>,
    covariance_m2: &Matrix3<f64>,
) -> Result<(f64, f64)> {
    if joint >= joints_rad.len() {
        return Err(HipsError::InvalidSetting {
            what: "measured joint".into(),
            reason: format!("joint {joint} of {} joints", joints_rad.len()),
        });
    }
    const H: f64 = 1e-6;
    let mut q = joints_rad.to_vec();
    let mut theta = q[joint];
    let derivative = |q: &mut Vec<f64>, theta: f64| -> Result<(Vector3<f64>, Vector3<f64>)> {
        q[joint] = theta + H;
        let plus = kinematics.fiducial_position(q)?;
        q[joint] = theta - H;
        let minus = kinematics.fiducial_position(q)?;
        q[joint] = theta;
        let at = kinematics.fiducial_position(q)?;
        Ok((at, (plus - minus) / (2.0 * H)))
    };
    let mut d = Vector3::zeros();
    for _ in 0..50 {
        let (at, dp) = derivative(&mut q, theta)?;
        d = dp;
        let dd = d.norm_squared();
        if dd.is_nan() || dd <= 1e-12 {
            return Err(HipsError::Backlash {
                joint,
                reason: format!(
                    "the fiducial does not move with the joint ({:.2e} m/rad): it sits on its axis",
                    dd.sqrt()
                ),
            });
        }
        let step = d.dot(&(point_m - at)) / dd;
        theta += step;
        if step.abs() < 1e-13 {
            break;
        }
    }
    if !theta.is_finite() {
        return Err(HipsError::NotFinite {
            what: format!("measured angle of joint {joint}"),
            value: theta,
        });
    }
    let dd = d.norm_squared();
    let var = (d.transpose() * covariance_m2 * d)[(0, 0)] / (dd * dd);
    Ok((theta, var.max(0.0).sqrt()))
}

fn move_arm<A: Arm>(
    arm: &mut A,
    goal: &[f64],
    timeout: std::time::Duration,
    what: String,
) -> Result<Vec<f64>> {
    arm.move_to(goal, timeout).map_err(|e| HipsError::Hardware {
        what,
        source: Box::new(e),
    })
}

/// Run the characterisation on the loop's hardware with its current camera models (fitted, or
/// nominal): every joint of `plan.joints` in turn, every test angle, both directions, then back
/// to the hold pose. `on_stop` is called after every stop (progress). The result's stops are
/// analysed with [`analyse`].
pub fn run_backlash<A, C, T, K>(
    hips: &mut HipsLoop<A, C, T, K>,
    plan: &BacklashPlan,
    mut on_stop: impl FnMut(&BacklashStop),
) -> Result<BacklashRun>
where
    A: Arm,
    C: StereoCamera,
    T: FiducialTracker,
    K: Kinematics,
{
    plan.validate(hips.arm.joint_count())?;
    let models = hips
        .models()
        .cloned()
        .ok_or_else(|| HipsError::InvalidSetting {
            what: "backlash run".into(),
            reason: "no camera models: give nominal or fitted models".into(),
        })?;
    let timeout = hips.settings.move_timeout;
    let mut stops = Vec::new();
    let mut misses = 0;
    move_arm(
        &mut hips.arm,
        &plan.hold_rad,
        timeout,
        "to the hold pose".into(),
    )?;
    for &j in &plan.joints {
        for &offset in &plan.offsets_rad {
            let goal_j = plan.hold_rad[j] + offset;
            for approach in [Approach::Up, Approach::Down] {
                let sign = match approach {
                    Approach::Up => -1.0,
                    Approach::Down => 1.0,
                };
                let mut q = plan.hold_rad.clone();
                q[j] = goal_j + sign * plan.overshoot_rad;
                let what = format!(
                    "joint {j} to {:.3}° ({approach:?} approach)",
                    goal_j.to_degrees()
                );
                move_arm(
                    &mut hips.arm,
                    &q,
                    timeout,
                    format!("moving {what}, overshoot"),
                )?;
                q[j] = goal_j;
                let reading = move_arm(&mut hips.arm, &q, timeout, format!("moving {what}"))?;
                let encoder_rad = *reading.get(j).ok_or_else(|| HipsError::JointCount {
                    what: "arm reading".into(),
                    expected: plan.hold_rad.len(),
                    got: reading.len(),
                })?;
                // The mean pixel over the captures; a capture missing either image spoils
                // the stop (a partial mean would mix poses of the tag's noise pattern).
                let mut sum = [nalgebra::Vector2::zeros(); 2];
                let mut seen = true;
                for _ in 0..plan.captures_per_stop {
                    let obs = hips.observe(reading.clone(), &format!("at {what}"))?;
                    match obs.pixels {
                        [Some(l), Some(r)] => {
                            sum[0] += l;
                            sum[1] += r;
                        }
                        _ => seen = false,
                    }
                }
                let n = plan.captures_per_stop as f64;
                let pixels = if seen {
                    [Some(sum[0] / n), Some(sum[1] / n)]
                } else {
                    [None, None]
                };
                let (measured_rad, measured_sigma_rad) = match pixels {
                    [Some(l), Some(r)] => {
                        let t = triangulate(
                            &models[0],
                            &models[1],
                            &l,
                            &r,
                            plan.pixel_sigma_px / n.sqrt(),
                            TriangulationMethod::Optimal,
                        )?;
                        let (m, s) = measured_joint_angle(
                            &hips.kinematics,
                            &reading,
                            j,
                            &t.point,
                            &t.covariance,
                        )?;
                        (Some(m), Some(s))
                    }
                    _ => {
                        misses += 1;
                        (None, None)
                    }
                };
                let stop = BacklashStop {
                    joint: j,
                    goal_rad: goal_j,
                    approach,
                    encoder_rad,
                    measured_rad,
                    measured_sigma_rad,
                };
                on_stop(&stop);
                stops.push(stop);
            }
        }
        move_arm(
            &mut hips.arm,
            &plan.hold_rad,
            timeout,
            format!("back to the hold pose after joint {j}"),
        )?;
    }
    let joints = analyse(&stops)?;
    Ok(BacklashRun {
        stops,
        joints,
        misses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chain_kinematics::ChainKinematics;
    use crate::kinematics::{Chain, IkOptions};

    #[test]
    fn the_measured_angle_recovers_a_rotation_and_its_sigma() {
        let k = ChainKinematics::new(Chain::paper_arm(), IkOptions::tool_pitch(0.7));
        let q = [0.2, -0.3, 1.1, 0.4];
        for j in 0..4 {
            let mut qt = q.to_vec();
            qt[j] += 0.01;
            let p = k.fiducial_position(&qt).unwrap();
            let cov = Matrix3::identity() * 1e-8;
            let (m, s) = measured_joint_angle(&k, &q, j, &p, &cov).unwrap();
            assert!((m - qt[j]).abs() < 1e-9, "joint {j}: {m} vs {}", qt[j]);
            // σ = 1e-4 m over the fiducial's lever arm.
            assert!(s > 1e-4 / 1.0 && s < 1e-4 / 0.05, "joint {j}: σ {s}");
        }
        let p = k.fiducial_position(&q).unwrap();
        assert!(measured_joint_angle(&k, &q, 4, &p, &Matrix3::zeros()).is_err());
    }
}
