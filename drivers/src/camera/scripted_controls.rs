//! A scripted [`ControlDevice`] for tests: controls with ranges and values, cameras that
//! ignore or refuse writes, and a log of every write.

use std::collections::BTreeMap;

use super::controls::{ControlDevice, ControlInfo, ControlRange};

/// One scripted control.
#[derive(Debug, Clone)]
pub struct ScriptedControl {
    /// Its description.
    pub info: ControlInfo,
    /// Its present value.
    pub value: i64,
    /// Writes are accepted but the value stays (a camera that ignores the control).
    pub ignores_writes: bool,
    /// Values the device refuses with EINVAL (menu entries it lacks).
    pub refuses: Vec<i64>,
}

/// A camera's controls, scripted.
#[derive(Debug, Clone, Default)]
pub struct ScriptedControls {
    /// The controls by id.
    pub controls: BTreeMap<u32, ScriptedControl>,
    /// Every accepted write (id, value), in order.
    pub writes: Vec<(u32, i64)>,
}

impl ScriptedControls {
    /// Add control `id` with range `min..=max`, default `default` and present `value`.
    pub fn with(mut self, id: u32, min: i64, max: i64, default: i64, value: i64) -> Self {
        self.controls.insert(
            id,
            ScriptedControl {
                info: ControlInfo {
                    range: ControlRange {
                        min,
                        max,
                        step: 1,
                        default,
                    },
                    read_only: false,
                },
                value,
                ignores_writes: false,
                refuses: Vec::new(),
            },
        );
        self
    }

    /// Make control `id` ignore writes.
    pub fn ignoring(mut self, id: u32) -> Self {
        if let Some(c) = self.controls.get_mut(&id) {
            c.ignores_writes = true;
        }
        self
    }

    /// Make control `id` refuse `value` with EINVAL.
    pub fn refusing(mut self, id: u32, value: i64) -> Self {
        if let Some(c) = self.controls.get_mut(&id) {
            c.refuses.push(value);
        }
        self
    }

    /// The present value of `id`.
    pub fn value(&self, id: u32) -> Option<i64> {
        self.controls.get(&id).map(|c| c.value)
    }
}

fn einval() -> std::io::Error {
    std::io::Error::from_raw_os_error(libc::EINVAL)
}

impl ControlDevice for ScriptedControls {
    fn query(&self, id: u32) -> std::io::Result<Option<ControlInfo>> {
        Ok(self.controls.get(&id).map(|c| c.info))
    }

    fn get(&self, id: u32) -> std::io::Result<i64> {
        self.controls.get(&id).map(|c| c.value).ok_or_else(einval)
    }

    fn set(&mut self, id: u32, value: i64) -> std::io::Result<()> {
        let c = self.controls.get_mut(&id).ok_or_else(einval)?;
        if c.info.read_only {
            return Err(std::io::Error::from_raw_os_error(libc::EACCES));
        }
        if c.refuses.contains(&value) || value < c.info.range.min || value > c.info.range.max {
            return Err(einval());
        }
        self.writes.push((id, value));
        if !c.ignores_writes {
            c.value = value;
        }
        Ok(())
    }
}
