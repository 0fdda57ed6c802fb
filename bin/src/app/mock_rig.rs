//! The built-in mock rig (`rigs/mock.toml`): what `hips demo`, `hips calibrate` and `hips
//! refit` use when no rig file is given. [`super::hardware::open_rig`] builds its simulated
//! arm and cameras from the `[mock]` section.

use anyhow::Result;

use crate::rig::LoadedRig;

/// The built-in mock rig file (`rigs/mock.toml`).
pub const MOCK_RIG_TOML: &str = include_str!("../../../rigs/mock.toml");

/// The built-in mock rig, parsed and validated.
pub fn default_mock_rig() -> Result<LoadedRig> {
    let rig = crate::rig::parse(MOCK_RIG_TOML, "rigs/mock.toml (built in)")?;
    Ok(LoadedRig { rig, path: None })
}
