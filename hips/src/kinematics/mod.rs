//! Kinematics of serial arms: the chain, forward kinematics and Jacobians, the kinematic
//! parameters the estimator can correct, inverse kinematics, loaders and presets.
//!
//! Pure computation in SI units (m, rad). Frames follow `docs/conventions.md`: everything is in
//! the chain's `world` (base) frame; transforms are named `a_from_b`.
//!
//! * [`chain`]: [`Chain`], [`Joint`], [`JointLimits`] — fixed transforms ([`Origin`], URDF
//!   style) and revolute joints, a tip transform to the flange, fiducial and tool points.
//! * [`fk`]: positions, `world_from_flange`, 3×n and 6×n geometric Jacobians.
//! * [`params`]: [`Perturbation`], `Chain::with_perturbation`, `Chain::fk_param_jacobian`.
//! * [`ik`]: damped least squares with limits; [`ik_options`]: orientation constraints,
//!   branches, options, the solution.
//! * [`analytic`]: the paper arm's closed-form IK.
//! * [`arm_config`]: the `[arm]` TOML table; [`urdf`]: URDF loading; [`urdf_write`]: writing
//!   a (corrected) chain as URDF.
//! * [`presets`]: `Chain::paper_arm()`, `Chain::openmanipulator_x()`.

pub mod analytic;
pub mod arm_config;
pub mod chain;
pub mod fk;
pub mod ik;
pub mod ik_options;
pub mod origin;
pub mod params;
pub mod presets;
pub mod urdf;
pub mod urdf_write;

pub use analytic::{paper_arm_ik, wrap_angle};
pub use arm_config::{ArmConfig, JointConfig, OriginConfig};
pub use chain::{Chain, Joint, JointLimits};
pub use fk::ChainPose;
pub use ik::{Branch, IkOptions, IkSolution, JointSign, OrientationConstraint};
pub use origin::Origin;
pub use params::Perturbation;
pub use presets::{PAPER_ARM_LENGTHS_M, PAPER_ARM_TRUTH_LENGTHS_M};
pub use urdf_write::{URDF_BASE_LINK, URDF_TIP_LINK};
