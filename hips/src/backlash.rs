//! Backlash characterisation: the analysis behind `hips backlash`.
//!
//! Each joint is brought to a set of angles from both directions while the others hold. At each
//! stop the fiducial is measured with the cameras (through the HIPS models) and turned into a
//! *measured* joint angle (the angle about the joint's axis that best explains the triangulated
//! fiducial, the other joints at their read values), and the encoder is read. A dead band of
//! width b makes the joint stop b/2 short of the goal on each side, so the measured angle
//! approached from above exceeds the one approached from below by b, while a motor-side encoder
//! does not see it. The backlash is therefore estimated, per joint, as the mean over the test
//! angles of
//!
//! ```text
//! b_i = (measured_down − measured_up) − (encoder_down − encoder_up)
//! ```
//!
//! ("down" = approached from above, moving in −angle; "up" = from below). Its uncertainty is
//! the larger of two estimates of the standard error of that mean: the spread of `b_i` over the
//! angles, and the measured angles' own σ (from the triangulation covariance) propagated. The
//! plain camera hysteresis (measured_down − measured_up) is reported too: an output-side
//! encoder (as in Dynamixel X servos) already contains part of it.
//!
//! The run that produces the stops is [`crate::backlash_run`].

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
    /// The angle measured through the cameras (rad); `None` when the fiducial was not seen.
    pub measured_rad: Option<f64>,
    /// 1σ of `measured_rad` from the triangulation covariance (rad), when known.
    #[serde(default)]
    pub measured_sigma_rad: Option<f64>,
}

/// The backlash estimate of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointBacklash {
    /// The joint (chain index).
    pub joint: usize,
    /// Backlash not seen by the encoder (deg).
    pub backlash_deg: f64,
    /// 1σ of `backlash_deg` (deg): the larger of `spread_sigma_deg` and
    /// `propagated_sigma_deg` (whichever is known); NaN when neither is.
    pub backlash_sigma_deg: f64,
    /// Standard error of the mean of the per-angle values (deg); NaN with one angle.
    pub spread_sigma_deg: f64,
    /// σ of the mean propagated from the measured angles' σ (deg); NaN when a stop has none.
    pub propagated_sigma_deg: f64,
    /// Hysteresis seen by the cameras alone (deg).
    pub camera_hysteresis_deg: f64,
    /// Hysteresis seen by the encoder alone (deg).
    pub encoder_hysteresis_deg: f64,
    /// Number of angles with both approaches measured.
    pub pairs: usize,
    /// Per-angle values: (goal in deg, b_i in deg).
    pub per_angle_deg: Vec<(f64, f64)>,
}

/// Estimate the backlash of every joint found in `stops`. A joint without a single angle
/// measured from both directions is an error naming it.
pub fn analyse(stops: &[BacklashStop]) -> Result<Vec<JointBacklash>> {
    let mut joints: Vec<usize> = stops.iter().map(|s| s.joint).collect();
    joints.sort_unstable();
    joints.dedup();
    let mut out = Vec::new();
    for j in joints {
        // Pair up and down stops by goal (goals compared to 1e-9 rad).
        let mut per_angle = Vec::new();
        let mut cam = Vec::new();
        let mut enc = Vec::new();
        let mut var_sum = 0.0;
        let of_joint: Vec<&BacklashStop> = stops.iter().filter(|s| s.joint == j).collect();
        for up in of_joint.iter().filter(|s| s.approach == Approach::Up) {
            let Some(down) = of_joint
                .iter()
                .find(|s| s.approach == Approach::Down && (s.goal_rad - up.goal_rad).abs() < 1e-9)
            else {
                continue;
            };
            let (Some(mu), Some(md)) = (up.measured_rad, down.measured_rad) else {
                continue;
            };
            let c = md - mu;
            let e = down.encoder_rad - up.encoder_rad;
            for (what, v) in [("measured", c), ("encoder", e)] {
                if !v.is_finite() {
                    return Err(HipsError::NotFinite {
                        what: format!("joint {j} {what} angle at goal {} rad", up.goal_rad),
                        value: v,
                    });
                }
            }
            var_sum += match (up.measured_sigma_rad, down.measured_sigma_rad) {
                (Some(a), Some(b)) => a * a + b * b,
                _ => f64::NAN,
            };
            per_angle.push((up.goal_rad.to_degrees(), (c - e).to_degrees()));
            cam.push(c);
            enc.push(e);
        }
        if per_angle.is_empty() {
            return Err(HipsError::Backlash {
                joint: j,
                reason: "no angle was measured from both directions (fiducial not seen?)".into(),
            });
        }
        let n = per_angle.len() as f64;
        let b: Vec<f64> = per_angle.iter().map(|p| p.1).collect();
        let mean = b.iter().sum::<f64>() / n;
        let spread = if per_angle.len() > 1 {
            (b.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt()
        } else {
            f64::NAN
        };
        let propagated = (var_sum.sqrt() / n).to_degrees();
        // f64::max ignores a NaN operand; both NaN stays NaN.
        let sigma = spread.max(propagated);
        out.push(JointBacklash {
            joint: j,
            backlash_deg: mean,
            backlash_sigma_deg: sigma,
            spread_sigma_deg: spread,
            propagated_sigma_deg: propagated,
            camera_hysteresis_deg: (cam.iter().sum::<f64>() / n).to_degrees(),
            encoder_hysteresis_deg: (enc.iter().sum::<f64>() / n).to_degrees(),
            pairs: per_angle.len(),
            per_angle_deg: per_angle,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(
        joint: usize,
        goal_deg: f64,
        approach: Approach,
        b_deg: f64,
        noise: f64,
    ) -> BacklashStop {
        let half = b_deg.to_radians() / 2.0;
        let goal = goal_deg.to_radians();
        let truth = match approach {
            Approach::Up => goal - half,
            Approach::Down => goal + half,
        };
        BacklashStop {
            joint,
            goal_rad: goal,
            approach,
            encoder_rad: goal,
            measured_rad: Some(truth + noise),
            measured_sigma_rad: Some(1e-4),
        }
    }

    #[test]
    fn a_dead_band_is_recovered_per_joint() {
        let mut stops = Vec::new();
        let noise = [1e-4, -2e-4, 0.5e-4, 1.5e-4, -1e-4];
        for (k, g) in [-20.0, -10.0, 0.0, 10.0, 20.0].into_iter().enumerate() {
            stops.push(stop(0, g, Approach::Up, 0.25, noise[k]));
            stops.push(stop(0, g, Approach::Down, 0.25, -noise[k]));
            stops.push(stop(2, g, Approach::Up, 0.9, 0.0));
            stops.push(stop(2, g, Approach::Down, 0.9, 0.0));
        }
        let r = analyse(&stops).unwrap();
        assert_eq!(r.len(), 2);
        assert!((r[0].backlash_deg - 0.25).abs() < 3.0 * r[0].backlash_sigma_deg + 1e-9);
        assert!(r[0].backlash_sigma_deg > 0.0);
        assert!(r[0].backlash_sigma_deg >= r[0].spread_sigma_deg);
        // σ 1e-4 rad per stop, 5 pairs: √(5·2·1e-8)/5 rad.
        let prop = (5.0 * 2e-8f64).sqrt() / 5.0;
        assert!((r[0].propagated_sigma_deg - prop.to_degrees()).abs() < 1e-12);
        assert!((r[1].backlash_sigma_deg - prop.to_degrees()).abs() < 1e-12);
        assert!((r[1].backlash_deg - 0.9).abs() < 1e-9);
        assert_eq!(r[1].pairs, 5);
    }

    #[test]
    fn an_encoder_that_sees_the_play_leaves_no_hidden_backlash() {
        let mut stops = Vec::new();
        for g in [0.0, 10.0] {
            for a in [Approach::Up, Approach::Down] {
                let mut s = stop(1, g, a, 0.5, 0.0);
                s.encoder_rad = s.measured_rad.unwrap();
                stops.push(s);
            }
        }
        let r = analyse(&stops).unwrap();
        assert!(r[0].backlash_deg.abs() < 1e-9);
        assert!((r[0].camera_hysteresis_deg - 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_joint_never_seen_from_both_sides_is_an_error_naming_it() {
        let mut s = stop(3, 0.0, Approach::Down, 0.25, 0.0);
        s.measured_rad = None;
        let stops = vec![stop(3, 0.0, Approach::Up, 0.25, 0.0), s];
        let e = analyse(&stops).unwrap_err().to_string();
        assert!(e.contains("joint 3"), "{e}");
    }
}
