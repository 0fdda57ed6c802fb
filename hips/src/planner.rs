//! The On-Line HIPS move planner (paper §2.3): the transition trajectory to a target, split
//! into N intermediate goals along an approach direction; joint moves subdivided so no joint
//! steps more than a limit; the stop rules of the approach.
//!
//! Pure computation: the loop in [`crate::hips_loop`] moves, samples, refits and re-targets
//! between the goals this module computes.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};
use crate::kinematics::Chain;
use crate::target_frame::TargetFrame;

/// What the planner and the loop need from an arm's nominal kinematic model. Angles in rad
/// in the chain's convention, points in the world (base) frame (m).
pub trait Kinematics {
    /// Number of joints.
    fn dof(&self) -> usize;
    /// Nominal forward kinematics of the end-effector fiducial at `q` (m).
    fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>>;
    /// Nominal inverse kinematics: joints that put the tool point at `target_m`, seeded with
    /// `seed`; `tool_axis` (unit, world) asks for that tool direction as well, when the chain
    /// can. Errors when the target is unreachable.
    fn inverse(
        &self,
        target_m: &Vector3<f64>,
        tool_axis: Option<&Vector3<f64>>,
        seed: &[f64],
    ) -> Result<Vec<f64>>;

    /// Lowest commandable angle of each joint (rad), if known: the backlash take-up waypoint
    /// never goes below it. `None` (the default): no limits known.
    fn lower_limits_rad(&self) -> Option<Vec<f64>> {
        None
    }

    /// The chain these kinematics compute with, when there is one: the bundle fit
    /// ([`crate::estimate::BundleEstimator`]) estimates corrections of it, and the backlash run
    /// takes joint axes, the flange frame and the tool point from it. `None` (the default):
    /// positions only, camera-only estimation.
    fn chain(&self) -> Option<&Chain> {
        None
    }

    /// The same kinematics (IK settings, limits) computing with `chain`, a corrected copy of
    /// [`Kinematics::chain`]: its FK and its IK (the corrected-chain IK). `None` (the
    /// default) when these kinematics cannot be corrected.
    fn with_chain(&self, chain: Chain) -> Option<Self>
    where
        Self: Sized,
    {
        let _ = chain;
        None
    }

    /// Every point of the arm the workspace box must contain at `q` (m, world), named: by
    /// default the fiducial only. A serial chain adds its moving joint origins and the tool
    /// point (see [`ChainKinematics`](crate::chain_kinematics::ChainKinematics)).
    fn guarded_points(
        &self,
        q: &[f64],
    ) -> Result<Vec<(crate::safety::GuardedPoint, Vector3<f64>)>> {
        Ok(vec![(
            crate::safety::GuardedPoint::Fiducial,
            self.fiducial_position(q)?,
        )])
    }
}

/// Where the approach comes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ApproachDirection {
    /// Against the target frame's normal: start at T̂ − d·ê_n (ê_n points away from the arm
    /// base, so this is the arm's side of the surface). Needs a frame target.
    AlongNormal,
    /// From `T̂ + d·standoff`, `standoff` a world direction (normalised). The paper study:
    /// (0, 0, −1), i.e. 0.10 m above the target with z down.
    Standoff(Vector3<f64>),
}

/// Settings of the transition trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlannerSettings {
    /// Number of intermediate goals N (the paper study: 20); goal j = N is the target.
    pub steps: usize,
    /// Distance of the first approach point from the target (m) (the paper study: 0.10).
    pub approach_distance_m: f64,
    /// Direction of the approach.
    pub direction: ApproachDirection,
    /// Largest change of any joint in one commanded move (rad); larger IK jumps are
    /// subdivided.
    pub max_joint_step_rad: f64,
    /// Stop early when the newest sample's residual is below this (px) …
    pub stop_residual_px: Option<f64>,
    /// … and the target estimate moved less than this since the previous step (m).
    pub stop_target_change_m: Option<f64>,
    /// Backlash take-up (rad, 0 = off): every move that ends at a sample or at the target
    /// ends with a stroke of at least this much in the increasing direction of every joint,
    /// so each joint's gears are always engaged on the same side when the arm stops (see
    /// [`take_up_waypoint`]). Set it above the largest joint backlash (`hips backlash`).
    #[serde(default)]
    pub backlash_takeup_rad: f64,
}

impl Default for PlannerSettings {
    /// The paper study's approach: 20 steps over 0.10 m from above (−z), joint steps ≤ 0.2 rad,
    /// no early stop.
    fn default() -> Self {
        Self {
            steps: 20,
            approach_distance_m: 0.10,
            direction: ApproachDirection::Standoff(Vector3::new(0.0, 0.0, -1.0)),
            max_joint_step_rad: 0.2,
            stop_residual_px: None,
            stop_target_change_m: None,
            backlash_takeup_rad: 0.0,
        }
    }
}

fn positive(what: &str, v: f64) -> Result<()> {
    if !v.is_finite() {
        return Err(HipsError::NotFinite {
            what: what.into(),
            value: v,
        });
    }
    if v <= 0.0 {
        return Err(HipsError::InvalidSetting {
            what: what.into(),
            reason: format!("{v} must be > 0"),
        });
    }
    Ok(())
}

impl PlannerSettings {
    /// Refuse zero steps, non-positive distances and steps, NaN, a zero standoff direction.
    pub fn validate(&self) -> Result<()> {
        if self.steps == 0 {
            return Err(HipsError::InvalidSetting {
                what: "planner steps".into(),
                reason: "must be ≥ 1".into(),
            });
        }
        if !self.approach_distance_m.is_finite() || self.approach_distance_m < 0.0 {
            return Err(HipsError::InvalidSetting {
                what: "approach_distance_m".into(),
                reason: format!("{} must be finite and ≥ 0", self.approach_distance_m),
            });
        }
        positive("max_joint_step_rad", self.max_joint_step_rad)?;
        if let Some(v) = self.stop_residual_px {
            positive("stop_residual_px", v)?;
        }
        if let Some(v) = self.stop_target_change_m {
            positive("stop_target_change_m", v)?;
        }
        if !self.backlash_takeup_rad.is_finite() || self.backlash_takeup_rad < 0.0 {
            return Err(HipsError::InvalidSetting {
                what: "backlash_takeup_rad".into(),
                reason: format!("{} must be finite and ≥ 0", self.backlash_takeup_rad),
            });
        }
        if let ApproachDirection::Standoff(d) = self.direction {
            if !(d.iter().all(|x| x.is_finite()) && d.norm() > 0.0) {
                return Err(HipsError::InvalidSetting {
                    what: "approach standoff direction".into(),
                    reason: format!("({}, {}, {}) is not a direction", d[0], d[1], d[2]),
                });
            }
        }
        Ok(())
    }

    /// Unit standoff direction s: the approach starts at T̂ + d·s.
    pub fn standoff(&self, frame: Option<&TargetFrame>) -> Result<Vector3<f64>> {
        match self.direction {
            ApproachDirection::Standoff(d) => Ok(d.normalize()),
            ApproachDirection::AlongNormal => {
                frame
                    .map(|f| -f.e_n)
                    .ok_or_else(|| HipsError::InvalidSetting {
                        what: "approach direction".into(),
                        reason: "AlongNormal needs a target frame (≥ 3 cues)".into(),
                    })
            }
        }
    }

    /// Goal of step j (1 … N) for the current target estimate: T̂ + (1 − j/N)·d·s (m).
    pub fn goal(&self, j: usize, target: &Vector3<f64>, standoff: &Vector3<f64>) -> Vector3<f64> {
        let f = 1.0 - (j.min(self.steps) as f64) / self.steps as f64;
        target + standoff * (f * self.approach_distance_m)
    }

    /// The start of the approach (step 0): T̂ + d·s.
    pub fn start(&self, target: &Vector3<f64>, standoff: &Vector3<f64>) -> Vector3<f64> {
        self.goal(0, target, standoff)
    }

    /// The joint moves from `from` to `to` (rad): subdivided by the joint-step limit, with the
    /// backlash take-up waypoint ([`take_up_waypoint`], above `lower_limits_rad` when given)
    /// before the last one when `backlash_takeup_rad` is set. Excludes `from`, ends with `to`.
    pub fn moves(
        &self,
        from: &[f64],
        to: &[f64],
        lower_limits_rad: Option<&[f64]>,
    ) -> Result<Vec<Vec<f64>>> {
        let mut w = subdivide(from, to, self.max_joint_step_rad)?;
        let before_last = match w.len() {
            0 | 1 => from.to_vec(),
            n => w[n - 2].clone(),
        };
        if let Some(t) =
            take_up_waypoint(&before_last, to, self.backlash_takeup_rad, lower_limits_rad)
        {
            let last = w.len().saturating_sub(1);
            w.insert(last, t);
        }
        Ok(w)
    }

    /// The stop rule after a step: both thresholds set and met.
    pub fn should_stop(
        &self,
        newest_residual_px: Option<f64>,
        target_change_m: Option<f64>,
    ) -> bool {
        match (
            self.stop_residual_px,
            self.stop_target_change_m,
            newest_residual_px,
            target_change_m,
        ) {
            (Some(rt), Some(tt), Some(r), Some(t)) => r < rt && t < tt,
            _ => false,
        }
    }
}

/// Joint waypoints from `from` to `to` (rad), equally spaced so no joint changes more than
/// `max_step_rad` between consecutive ones; ends with `to`, excludes `from`.
pub fn subdivide(from: &[f64], to: &[f64], max_step_rad: f64) -> Result<Vec<Vec<f64>>> {
    if from.len() != to.len() {
        return Err(HipsError::InvalidSetting {
            what: "joint vectors".into(),
            reason: format!("{} and {} joints", from.len(), to.len()),
        });
    }
    positive("max_joint_step_rad", max_step_rad)?;
    let jump = from
        .iter()
        .zip(to)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0f64, f64::max);
    if !jump.is_finite() {
        return Err(HipsError::NotFinite {
            what: "joint goal".into(),
            value: jump,
        });
    }
    let pieces = ((jump / max_step_rad).ceil() as usize).max(1);
    Ok((1..=pieces)
        .map(|k| {
            let t = k as f64 / pieces as f64;
            from.iter().zip(to).map(|(a, b)| a + t * (b - a)).collect()
        })
        .collect())
}

/// The backlash take-up waypoint of a move from `from` to `to` (rad): `to` with every joint
/// whose last stroke `to − from` would be shorter than `takeup_rad` set back to
/// `to − takeup_rad` (but not below its `lower_limits_rad`, when given); `None` when no joint
/// needs it (or `takeup_rad` is 0).
///
/// Moving through the waypoint makes every joint arrive at `to` in the increasing direction
/// after at least `takeup_rad` of travel. With `takeup_rad` above the joint's backlash its
/// gears then rest engaged on the same side at every stop, so the link sits at the same
/// offset from the encoder reading each time, an offset the camera models (and the bundle's
/// joint offsets) absorb instead of a ± dead band that depends on the move before. A joint
/// whose goal is within `takeup_rad` of its lower limit gets the travel that is left.
pub fn take_up_waypoint(
    from: &[f64],
    to: &[f64],
    takeup_rad: f64,
    lower_limits_rad: Option<&[f64]>,
) -> Option<Vec<f64>> {
    if takeup_rad <= 0.0 {
        return None;
    }
    let w: Vec<f64> = from
        .iter()
        .zip(to)
        .enumerate()
        .map(|(j, (a, b))| {
            if b - a < takeup_rad {
                let lo = lower_limits_rad
                    .and_then(|l| l.get(j).copied())
                    .unwrap_or(f64::NEG_INFINITY);
                (b - takeup_rad).max(lo).min(*b)
            } else {
                *b
            }
        })
        .collect();
    (w.iter().zip(to).any(|(a, b)| a != b)).then_some(w)
}

/// IK for a Cartesian goal seeded at `current`, as joint waypoints within the joint-step limit.
pub fn plan_move<K: Kinematics>(
    kin: &K,
    current: &[f64],
    goal_m: &Vector3<f64>,
    tool_axis: Option<&Vector3<f64>>,
    max_step_rad: f64,
) -> Result<Vec<Vec<f64>>> {
    let q = kin.inverse(goal_m, tool_axis, current)?;
    subdivide(current, &q, max_step_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_go_from_standoff_to_target() {
        let s = PlannerSettings::default();
        let t = Vector3::new(0.5, 0.0, 0.2);
        let up = s.standoff(None).unwrap();
        assert!((s.start(&t, &up) - Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-12);
        assert!((s.goal(10, &t, &up) - Vector3::new(0.5, 0.0, 0.15)).norm() < 1e-12);
        assert!((s.goal(20, &t, &up) - t).norm() < 1e-12);
        let n = PlannerSettings {
            direction: ApproachDirection::AlongNormal,
            ..s
        };
        assert!(n.standoff(None).is_err());
    }

    #[test]
    fn subdivision_respects_the_joint_step() {
        let w = subdivide(&[0.0, 0.0], &[1.0, -0.3], 0.25).unwrap();
        assert_eq!(w.len(), 4);
        assert_eq!(w[3], vec![1.0, -0.3]);
        let mut prev = vec![0.0, 0.0];
        for q in &w {
            for (a, b) in prev.iter().zip(q) {
                assert!((b - a).abs() <= 0.25 + 1e-12);
            }
            prev = q.clone();
        }
        assert_eq!(subdivide(&[0.0], &[0.1], 0.25).unwrap().len(), 1);
        assert!(subdivide(&[0.0], &[0.1, 0.0], 0.25).is_err());
    }

    #[test]
    fn take_up_makes_every_joint_arrive_increasing() {
        let t = 0.01;
        // Joint 0 goes up far enough, joint 1 goes down, joint 2 up by less than t, joint 3
        // does not move.
        let from = [0.0, 0.5, 0.2, -0.3];
        let to = [0.1, 0.4, 0.205, -0.3];
        let w = take_up_waypoint(&from, &to, t, None).unwrap();
        assert_eq!(w[0], 0.1);
        assert!((w[1] - 0.39).abs() < 1e-15 && (w[2] - 0.195).abs() < 1e-15);
        assert!((w[3] + 0.31).abs() < 1e-15);
        for (a, b) in w.iter().zip(&to) {
            assert!(b - a == 0.0 || b - a >= t - 1e-15);
        }
        assert_eq!(take_up_waypoint(&[0.0, 0.0], &[0.5, 0.02], t, None), None);
        assert_eq!(take_up_waypoint(&from, &to, 0.0, None), None);
        // A lower limit leaves what travel there is, and none at the limit itself.
        let lo = [-1.0, 0.395, 0.205, -1.0];
        let w = take_up_waypoint(&from, &to, t, Some(&lo)).unwrap();
        assert!((w[1] - 0.395).abs() < 1e-15 && w[2] == 0.205);
        let at_limit = take_up_waypoint(&[0.3], &[0.2], t, Some(&[0.2]));
        assert_eq!(at_limit, None);
    }

    #[test]
    fn moves_put_the_take_up_before_the_last_move() {
        let mut s = PlannerSettings {
            max_joint_step_rad: 0.25,
            ..PlannerSettings::default()
        };
        let (from, to) = ([0.0, 0.0], [-0.6, 0.1]);
        assert_eq!(
            s.moves(&from, &to, None).unwrap(),
            subdivide(&from, &to, 0.25).unwrap()
        );
        s.backlash_takeup_rad = 0.02;
        let m = s.moves(&from, &to, None).unwrap();
        assert_eq!(m.len(), 4);
        assert_eq!(m[3], to.to_vec());
        // The waypoint: joint 0 under the goal, joint 1 (0.1/3 per step > 0.02) on its way.
        assert!((m[2][0] + 0.62).abs() < 1e-12 && (m[2][1] - 0.1).abs() < 1e-12);
        s.backlash_takeup_rad = -1.0;
        assert!(s.validate().is_err());
    }

    #[test]
    fn stop_rule_needs_both_thresholds() {
        let mut s = PlannerSettings::default();
        assert!(!s.should_stop(Some(0.0), Some(0.0)));
        s.stop_residual_px = Some(0.5);
        s.stop_target_change_m = Some(1e-4);
        assert!(s.should_stop(Some(0.3), Some(5e-5)));
        assert!(!s.should_stop(Some(0.6), Some(5e-5)));
        assert!(!s.should_stop(None, Some(5e-5)));
        assert!(s.validate().is_ok());
        s.steps = 0;
        assert!(s.validate().is_err());
    }
}
