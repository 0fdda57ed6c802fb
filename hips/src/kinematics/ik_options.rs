//! The IK problem statement: orientation constraints, branch selection, solver options, and
//! the solution returned by [`Chain::solve_ik`](super::Chain::solve_ik).

use nalgebra::{Unit, Vector3};

/// An orientation requirement on the tool axis, in addition to the position target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrientationConstraint {
    /// Tool axis at this angle (rad) below the horizontal plane (the plane normal to
    /// [`Chain::down`](super::Chain::down)); positive is below. For the paper arm this is
    /// `a4 = q2 + q3 + q4`.
    /// Must be within ±π/2.
    ToolPitch(f64),
    /// Tool axis along this world direction (unit).
    ToolAxis(Unit<Vector3<f64>>),
}

/// The sign of one joint's value, used to select an IK branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JointSign {
    /// Joint index in the chain (0-based).
    pub joint: usize,
    /// `true`: the joint value must be > 0; `false`: < 0.
    pub positive: bool,
}

impl JointSign {
    /// Whether `q` is on this branch.
    pub fn holds(&self, q: &[f64]) -> bool {
        q.get(self.joint)
            .is_some_and(|&v| if self.positive { v > 0.0 } else { v < 0.0 })
    }
}

/// Which IK branch to return.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Branch {
    /// The first solution found.
    #[default]
    Any,
    /// A solution on this branch if one is found, otherwise any solution.
    Prefer(JointSign),
    /// Only solutions on this branch; none is [`HipsError::Unreachable`](crate::HipsError::Unreachable).
    Require(JointSign),
}

/// Settings of [`Chain::solve_ik`](super::Chain::solve_ik).
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Orientation requirement, if any.
    pub orientation: Option<OrientationConstraint>,
    /// Branch selection.
    pub branch: Branch,
    /// The point that goes to the target, in the flange frame (m); `None` is the tool point.
    pub point_in_flange: Option<Vector3<f64>>,
    /// Converged when the position error is below this (m).
    pub position_tolerance_m: f64,
    /// Converged when the orientation error is below this (rad).
    pub orientation_tolerance_rad: f64,
    /// Iterations per start.
    pub max_iterations: usize,
    /// Extra starts after the seed.
    pub restarts: usize,
    /// Length (m) that one radian of orientation error counts as.
    pub orientation_weight_m: f64,
    /// Largest joint change per iteration (rad).
    pub max_step_rad: f64,
    /// A solution whose task Jacobian condition number exceeds this is flagged
    /// [`IkSolution::near_singular`].
    pub singular_condition: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            orientation: None,
            branch: Branch::Any,
            point_in_flange: None,
            position_tolerance_m: 1e-7,
            orientation_tolerance_rad: 1e-7,
            max_iterations: 200,
            restarts: 48,
            orientation_weight_m: 0.1,
            max_step_rad: 0.5,
            singular_condition: 1e3,
        }
    }
}

impl IkOptions {
    /// Defaults with a tool pitch (rad) below horizontal.
    pub fn tool_pitch(pitch_rad: f64) -> Self {
        Self {
            orientation: Some(OrientationConstraint::ToolPitch(pitch_rad)),
            ..Self::default()
        }
    }

    /// The same options with `branch`.
    pub fn with_branch(mut self, branch: Branch) -> Self {
        self.branch = branch;
        self
    }
}

/// A solved IK problem.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values (rad), within the limits.
    pub q: Vec<f64>,
    /// Distance from the point to the target (m).
    pub position_error_m: f64,
    /// Orientation error (rad): pitch difference or angle between axes; 0 without constraint.
    pub orientation_error_rad: f64,
    /// Iterations used by the start that converged.
    pub iterations: usize,
    /// Which start converged: 0 is the seed.
    pub start: usize,
    /// Condition number of the weighted task Jacobian at the solution: σ₁/σₖ over the task's
    /// k dimensions (3 position, +1 tool pitch, +2 tool axis); infinite when singular.
    pub condition: f64,
    /// `condition` exceeds [`IkOptions::singular_condition`]: the target is near a singular
    /// configuration (outstretched, folded, wrist on the yaw axis); small target errors move the
    /// joints a lot.
    pub near_singular: bool,
}
