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

/// The rig file at `path`, or the built-in mock rig when none is given.
pub fn rig_or_default(path: Option<&std::path::Path>) -> Result<LoadedRig> {
    match path {
        Some(p) => Ok(crate::rig::load(p)?),
        None => default_mock_rig(),
    }
}
