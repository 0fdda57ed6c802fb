//! The serial kinematic chain: fixed transforms and revolute joints, URDF style.

use nalgebra::{Isometry3, Unit, Vector3};

use super::origin::Origin;
use crate::error::{HipsError, Result};

/// Limits of one revolute joint (rad), on the commanded joint value `q` (the value the
/// encoders report, before the zero offset is added). `-inf`/`+inf` mean no limit (a
/// continuous joint); NaN is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest allowed joint value (rad), or `-inf`.
    pub lower: f64,
    /// Highest allowed joint value (rad), or `+inf`.
    pub upper: f64,
}

impl JointLimits {
    /// Limits `[lower, upper]` (rad). Refuses NaN, `lower > upper`, `lower = +inf` and
    /// `upper = -inf`; `what` names the field in the error.
    pub fn new(lower: f64, upper: f64, what: &str) -> Result<Self> {
        if lower.is_nan() || lower == f64::INFINITY {
            return Err(HipsError::NotFinite {
                what: format!("{what} lower limit"),
                value: lower,
            });
        }
        if upper.is_nan() || upper == f64::NEG_INFINITY {
            return Err(HipsError::NotFinite {
                what: format!("{what} upper limit"),
                value: upper,
            });
        }
        if lower > upper {
            return Err(HipsError::InvalidChain {
                field: what.to_string(),
                reason: format!("lower limit {lower} rad is above upper limit {upper} rad"),
            });
        }
        Ok(Self { lower, upper })
    }

    /// No limits: a continuous joint.
    pub fn unlimited() -> Self {
        Self {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
        }
    }

    /// Whether `q` (rad) is within the limits (inclusive).
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }

    /// `q` clamped into the limits (rad).
    pub fn clamp(&self, q: f64) -> f64 {
        q.clamp(self.lower, self.upper)
    }

    /// A finite interval to draw IK starts from: the limits, each side capped at ±π.
    pub fn sampling_interval(&self) -> (f64, f64) {
        let lo = self.lower.max(-std::f64::consts::PI);
        let hi = self.upper.min(std::f64::consts::PI);
        if lo <= hi {
            (lo, hi)
        } else {
            // Limits entirely beyond ±π on one side: use them, capped to one turn.
            (
                self.lower,
                self.lower + (self.upper - self.lower).min(std::f64::consts::TAU),
            )
        }
    }
}

/// One revolute joint of a serial chain, with the fixed transform that places it.
///
/// The frame of joint `i` at joint value `q` is
/// `parent_from_joint = origin.isometry() · Rot(axis, q + zero_offset)`, where the parent is the
/// frame of joint `i − 1` (or the world frame for the first joint).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    name: String,
    origin: Origin,
    axis: Unit<Vector3<f64>>,
    limits: JointLimits,
    zero_offset: f64,
    origin_iso: Isometry3<f64>,
}

impl Joint {
    /// A revolute joint. `origin` places the joint frame in its parent frame (m, rad), `axis` is
    /// the rotation axis in the joint frame (normalised here; a zero or non-finite axis is
    /// refused), `limits` bound the commanded value, zero offset 0.
    pub fn revolute(
        name: impl Into<String>,
        origin: Origin,
        axis: Vector3<f64>,
        limits: JointLimits,
    ) -> Result<Self> {
        let name = name.into();
        origin.validate(&format!("joint `{name}` origin"))?;
        let norm = axis.norm();
        if !norm.is_finite() || norm < 1e-9 {
            return Err(HipsError::InvalidChain {
                field: format!("joint `{name}` axis"),
                reason: format!(
                    "axis ({}, {}, {}) is not a usable direction",
                    axis.x, axis.y, axis.z
                ),
            });
        }
        Ok(Self {
            origin_iso: origin.isometry(),
            name,
            origin,
            axis: Unit::new_normalize(axis),
            limits,
            zero_offset: 0.0,
        })
    }

    /// The same joint with a zero offset (rad): the geometric angle is `q + zero_offset`.
    pub fn with_zero_offset(mut self, zero_offset_rad: f64) -> Result<Self> {
        if !zero_offset_rad.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("joint `{}` zero offset", self.name),
                value: zero_offset_rad,
            });
        }
        self.zero_offset = zero_offset_rad;
        Ok(self)
    }

    /// The joint's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The fixed transform `parent_from_joint` at zero joint angle (m, rad).
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// The same, as an isometry.
    pub fn origin_isometry(&self) -> &Isometry3<f64> {
        &self.origin_iso
    }

    /// Rotation axis, unit, in the joint frame.
    pub fn axis(&self) -> &Unit<Vector3<f64>> {
        &self.axis
    }

    /// Limits of the commanded value (rad).
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// Zero offset (rad), added to the commanded value to get the geometric angle.
    pub fn zero_offset(&self) -> f64 {
        self.zero_offset
    }

    pub(crate) fn set_origin_xyz(&mut self, xyz: Vector3<f64>) {
        self.origin.xyz = xyz;
        self.origin_iso = self.origin.isometry();
    }
}

/// A serial chain of revolute joints ending in a flange, with a fiducial point and a tool
/// point fixed to the flange.
///
/// Frames: `world` (the arm base, see `docs/conventions.md`), one frame per joint, and the
/// `flange` frame, placed by the fixed `tip` transform in the last joint's frame
/// (`last_joint_from_flange`; URDF fixed joints after the last moving joint fold into it).
/// The fiducial, the tool point and the tool axis are given in the flange frame.
///
/// `down` is the world direction called "below": the tool pitch of
/// [`OrientationConstraint::ToolPitch`](super::ik::OrientationConstraint) is the angle of the
/// tool axis below the plane normal to `down`.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    name: String,
    joints: Vec<Joint>,
    tip: Origin,
    tip_iso: Isometry3<f64>,
    fiducial: Vector3<f64>,
    fiducial_corners: Option<[Vector3<f64>; 4]>,
    tool: Vector3<f64>,
    tool_axis: Unit<Vector3<f64>>,
    down: Unit<Vector3<f64>>,
}

fn unit(v: Vector3<f64>, what: &str) -> Result<Unit<Vector3<f64>>> {
    let n = v.norm();
    if !n.is_finite() || n < 1e-9 {
        return Err(HipsError::InvalidChain {
            field: what.to_string(),
            reason: format!("({}, {}, {}) is not a usable direction", v.x, v.y, v.z),
        });
    }
    Ok(Unit::new_normalize(v))
}

fn finite_point(v: Vector3<f64>, what: &str) -> Result<Vector3<f64>> {
    for (i, c) in v.iter().enumerate() {
        if !c.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("{what}[{i}]"),
                value: *c,
            });
        }
    }
    Ok(v)
}

impl Chain {
    /// A chain from its joints (base to tip) and the tip transform `last_joint_from_flange`.
    /// Fiducial and tool start at the flange origin, the tool axis is the flange's +x, and
    /// `down` is world −z (URDF/ROS convention, z up); change them with the `with_*` methods.
    /// Refuses an empty chain and duplicate joint names.
    pub fn new(name: impl Into<String>, joints: Vec<Joint>, tip: Origin) -> Result<Self> {
        if joints.is_empty() {
            return Err(HipsError::InvalidChain {
                field: "joints".into(),
                reason: "a chain needs at least one joint".into(),
            });
        }
        for (i, j) in joints.iter().enumerate() {
            if joints[..i].iter().any(|k| k.name == j.name) {
                return Err(HipsError::InvalidChain {
                    field: format!("joints[{i}].name"),
                    reason: format!("joint name `{}` is used twice", j.name),
                });
            }
        }
        tip.validate("tip")?;
        Ok(Self {
            name: name.into(),
            joints,
            tip_iso: tip.isometry(),
            tip,
            fiducial: Vector3::zeros(),
            fiducial_corners: None,
            tool: Vector3::zeros(),
            tool_axis: Vector3::x_axis(),
            down: -Vector3::z_axis(),
        })
    }

    /// The same chain with the fiducial at `fiducial_m` in the flange frame (m).
    pub fn with_fiducial(mut self, fiducial_m: Vector3<f64>) -> Result<Self> {
        self.fiducial = finite_point(fiducial_m, "fiducial")?;
        Ok(self)
    }

    /// The same chain with a square tag's four corners at `corners_m` in the flange frame (m),
    /// in order around the square (either way round: the bundle fit matches them to a
    /// detector's corners, see [`crate::estimate::bundle`]).
    pub fn with_fiducial_corners(mut self, corners_m: [Vector3<f64>; 4]) -> Result<Self> {
        for (i, c) in corners_m.iter().enumerate() {
            finite_point(*c, &format!("fiducial corner {i}"))?;
        }
        self.fiducial_corners = Some(corners_m);
        Ok(self)
    }

    /// The same chain with the fiducial point and corners of `other` (e.g. a corrected chain
    /// read from a URDF, given the fiducial of the nominal one).
    pub fn with_fiducial_of(mut self, other: &Chain) -> Self {
        self.fiducial = other.fiducial;
        self.fiducial_corners = other.fiducial_corners;
        self
    }

    /// The same chain with other joint limits (rad, `(lower, upper)` per joint, base first),
    /// e.g. a servo's range narrower than the preset's. Errors name the joint.
    pub fn with_joint_limits(mut self, limits_rad: &[(f64, f64)]) -> Result<Self> {
        if limits_rad.len() != self.joints.len() {
            return Err(HipsError::InvalidChain {
                field: "joint limits".into(),
                reason: format!(
                    "{} limit pairs for {} joints",
                    limits_rad.len(),
                    self.joints.len()
                ),
            });
        }
        for (j, (lo, hi)) in self.joints.iter_mut().zip(limits_rad) {
            j.limits = JointLimits::new(*lo, *hi, &format!("joint `{}`", j.name))?;
        }
        Ok(self)
    }

    /// The same chain with the tool point at `tool_m` in the flange frame (m).
    pub fn with_tool(mut self, tool_m: Vector3<f64>) -> Result<Self> {
        self.tool = finite_point(tool_m, "tool")?;
        Ok(self)
    }

    /// The same chain with the tool axis `axis` (flange frame; normalised here).
    pub fn with_tool_axis(mut self, axis: Vector3<f64>) -> Result<Self> {
        self.tool_axis = unit(axis, "tool_axis")?;
        Ok(self)
    }

    /// The same chain with the world direction "below" (normalised here).
    pub fn with_down(mut self, down: Vector3<f64>) -> Result<Self> {
        self.down = unit(down, "down")?;
        Ok(self)
    }

    /// The same chain under another name.
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The chain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The joints, base to tip.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    pub(crate) fn joints_mut(&mut self) -> &mut [Joint] {
        &mut self.joints
    }

    /// The tip transform `last_joint_from_flange` (m, rad).
    pub fn tip(&self) -> &Origin {
        &self.tip
    }

    /// The tip transform as an isometry.
    pub fn tip_isometry(&self) -> &Isometry3<f64> {
        &self.tip_iso
    }

    pub(crate) fn set_tip_xyz(&mut self, xyz: Vector3<f64>) {
        self.tip.xyz = xyz;
        self.tip_iso = self.tip.isometry();
    }

    /// The fiducial point in the flange frame (m).
    pub fn fiducial(&self) -> &Vector3<f64> {
        &self.fiducial
    }

    /// A square tag's corners in the flange frame (m), if the fiducial is one.
    pub fn fiducial_corners(&self) -> Option<&[Vector3<f64>; 4]> {
        self.fiducial_corners.as_ref()
    }

    /// The tool point in the flange frame (m).
    pub fn tool(&self) -> &Vector3<f64> {
        &self.tool
    }

    /// The tool axis, unit, in the flange frame.
    pub fn tool_axis(&self) -> &Unit<Vector3<f64>> {
        &self.tool_axis
    }

    /// The world direction "below", unit.
    pub fn down(&self) -> &Unit<Vector3<f64>> {
        &self.down
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Checks that `q` has one finite value per joint; `what` names the vector in errors.
    pub fn check_joint_vector(&self, q: &[f64], what: &str) -> Result<()> {
        if q.len() != self.joints.len() {
            return Err(HipsError::JointCount {
                what: what.to_string(),
                expected: self.joints.len(),
                got: q.len(),
            });
        }
        for (j, v) in self.joints.iter().zip(q) {
            if !v.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("{what}: joint `{}`", j.name),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    /// Checks `q` as [`check_joint_vector`](Self::check_joint_vector) does and that every
    /// value is within its joint's limits.
    pub fn check_limits(&self, q: &[f64]) -> Result<()> {
        self.check_joint_vector(q, "joint angles")?;
        for (j, &v) in self.joints.iter().zip(q) {
            if !j.limits.contains(v) {
                return Err(HipsError::JointLimit {
                    joint: j.name.clone(),
                    value_rad: v,
                    lower_rad: j.limits.lower,
                    upper_rad: j.limits.upper,
                });
            }
        }
        Ok(())
    }

    /// `q` with every value clamped into its joint's limits (rad). `q` must have `dof()`
    /// values (extra values are dropped, missing ones are not invented).
    pub fn clamp_to_limits(&self, q: &[f64]) -> Vec<f64> {
        self.joints
            .iter()
            .zip(q)
            .map(|(j, &v)| j.limits.clamp(v))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint(name: &str) -> Joint {
        Joint::revolute(
            name,
            Origin::identity(),
            Vector3::z(),
            JointLimits::new(-1.0, 1.0, "test").unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn joint_limits_can_be_narrowed_and_bad_ones_are_named() {
        let c = Chain::new("c", vec![joint("a"), joint("b")], Origin::identity()).unwrap();
        let n = c
            .clone()
            .with_joint_limits(&[(-0.5, 0.5), (0.0, 1.0)])
            .unwrap();
        assert_eq!(n.joints()[0].limits().upper, 0.5);
        assert!(!n.joints()[1].limits().contains(-0.1));
        assert!(c.clone().with_joint_limits(&[(-0.5, 0.5)]).is_err());
        let e = c.with_joint_limits(&[(0.0, 1.0), (1.0, -1.0)]).unwrap_err();
        assert!(e.to_string().contains('b'), "{e}");
    }

    #[test]
    fn limits_refuse_bad_values() {
        assert!(JointLimits::new(1.0, -1.0, "j").is_err());
        assert!(JointLimits::new(f64::NAN, 1.0, "j").is_err());
        assert!(JointLimits::new(-1.0, f64::NEG_INFINITY, "j").is_err());
        let l = JointLimits::new(f64::NEG_INFINITY, f64::INFINITY, "j").unwrap();
        assert!(l.contains(1e9));
        assert_eq!(
            l.sampling_interval(),
            (-std::f64::consts::PI, std::f64::consts::PI)
        );
    }

    #[test]
    fn duplicate_names_and_zero_axis_refused() {
        let e = Chain::new("c", vec![joint("a"), joint("a")], Origin::identity()).unwrap_err();
        assert!(e.to_string().contains("joints[1].name"), "{e}");
        let e = Joint::revolute(
            "z",
            Origin::identity(),
            Vector3::zeros(),
            JointLimits::unlimited(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("joint `z` axis"), "{e}");
        assert!(Chain::new("c", vec![], Origin::identity()).is_err());
    }

    #[test]
    fn limit_check_names_the_joint() {
        let c = Chain::new("c", vec![joint("a"), joint("b")], Origin::identity()).unwrap();
        c.check_limits(&[0.5, -0.5]).unwrap();
        let e = c.check_limits(&[0.5, -1.5]).unwrap_err();
        assert!(
            matches!(e, HipsError::JointLimit { ref joint, .. } if joint == "b"),
            "{e}"
        );
        let e = c.check_limits(&[0.5]).unwrap_err();
        assert!(matches!(
            e,
            HipsError::JointCount {
                expected: 2,
                got: 1,
                ..
            }
        ));
        let e = c.check_limits(&[0.5, f64::NAN]).unwrap_err();
        assert!(matches!(e, HipsError::NotFinite { .. }));
        assert_eq!(c.clamp_to_limits(&[3.0, -3.0]), vec![1.0, -1.0]);
    }
}
