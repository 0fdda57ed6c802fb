//! The kinematic corrections a bundle fit ([`crate::estimate::bundle`]) may estimate, named
//! against a chain's parameter list (`Chain::param_names`, layout in
//! [`crate::kinematics::params`]).
//!
//! What a real arm gets wrong, and the data of stereo fiducial observations can carry: the
//! link lengths (the non-zero components of each joint origin's and of the tip's nominal
//! translation) and the joint zero offsets (encoder zeros). [`Corrections::All`] adds every
//! other translation component (lateral offsets). Whatever set is asked for, the fit's rank
//! test on the column-scaled Jacobian drops the corrections the cameras' free poses absorb (the
//! base joint's translation and yaw offset, a common scale of all lengths) and says which and
//! why in [`crate::estimate::BundleResult::dropped`].

use std::fmt;
use std::str::FromStr;

use crate::error::{HipsError, Result};
use crate::kinematics::Chain;

/// A nominal translation component smaller than this (m) is not a link length.
pub const LINK_LENGTH_MIN_M: f64 = 1e-6;

/// Which kinematic corrections a bundle fit may estimate.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Corrections {
    /// No kinematic correction: the bundle fit is a joint fit of both cameras only.
    None,
    /// The link lengths (non-zero components of the nominal joint-origin and tip translations,
    /// in chain order) and every joint's zero offset. The default.
    #[default]
    LengthsAndOffsets,
    /// Every translation component and every zero offset (`Chain::param_names()` in order).
    All,
    /// These parameters, by name (`elbow.origin.x`, `tip.origin.x`, `wrist.zero_offset`), in
    /// the order the rank test tries them.
    Named(Vec<String>),
}

impl Corrections {
    /// Indices into `chain.param_names()` of the candidates, in the order the rank test tries
    /// them. Errors naming an unknown parameter.
    pub fn candidates(&self, chain: &Chain) -> Result<Vec<usize>> {
        let names = chain.param_names();
        let n = chain.dof();
        Ok(match self {
            Corrections::None => Vec::new(),
            Corrections::All => (0..chain.param_count()).collect(),
            Corrections::LengthsAndOffsets => {
                let nominal = chain.param_values();
                let mut v: Vec<usize> = (0..3 * (n + 1))
                    .filter(|&i| nominal[i].abs() > LINK_LENGTH_MIN_M)
                    .collect();
                v.extend(3 * (n + 1)..chain.param_count());
                v
            }
            Corrections::Named(list) => list
                .iter()
                .map(|w| {
                    names
                        .iter()
                        .position(|n| n == w)
                        .ok_or_else(|| HipsError::InvalidSetting {
                            what: format!("kinematic correction `{w}`"),
                            reason: format!(
                                "chain `{}` has no such parameter (it has {})",
                                chain.name(),
                                names.join(", ")
                            ),
                        })
                })
                .collect::<Result<Vec<_>>>()?,
        })
    }
}

impl fmt::Display for Corrections {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Corrections::None => write!(f, "none"),
            Corrections::LengthsAndOffsets => write!(f, "lengths+offsets"),
            Corrections::All => write!(f, "all"),
            Corrections::Named(v) => write!(f, "{}", v.join(",")),
        }
    }
}

impl FromStr for Corrections {
    type Err = HipsError;

    /// `none`, `lengths+offsets`, `all`, or a comma-separated list of parameter names.
    fn from_str(text: &str) -> Result<Self> {
        Ok(match text.trim() {
            "none" => Corrections::None,
            "lengths+offsets" => Corrections::LengthsAndOffsets,
            "all" => Corrections::All,
            "" => {
                return Err(HipsError::InvalidSetting {
                    what: "kinematic corrections".into(),
                    reason: "empty: expected none, lengths+offsets, all or parameter names".into(),
                })
            }
            list => Corrections::Named(list.split(',').map(|s| s.trim().to_string()).collect()),
        })
    }
}

/// A correction asked for that the fit does not estimate, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedCorrection {
    /// The parameter's name (`Chain::param_names`).
    pub name: String,
    /// Why it was dropped.
    pub reason: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_arm_lengths_and_offsets() {
        let c = Chain::paper_arm();
        let names = c.param_names();
        let got: Vec<&str> = Corrections::LengthsAndOffsets
            .candidates(&c)
            .unwrap()
            .iter()
            .map(|&i| names[i].as_str())
            .collect();
        assert_eq!(
            got,
            [
                "elbow.origin.x",
                "wrist.origin.x",
                "tip.origin.x",
                "yaw.zero_offset",
                "shoulder.zero_offset",
                "elbow.zero_offset",
                "wrist.zero_offset"
            ]
        );
        assert_eq!(Corrections::All.candidates(&c).unwrap().len(), 19);
        assert!(Corrections::None.candidates(&c).unwrap().is_empty());
        let named: Corrections = "tip.origin.x, wrist.zero_offset".parse().unwrap();
        assert_eq!(named.candidates(&c).unwrap(), vec![12, 18]);
        let e = Corrections::Named(vec!["tip.origin.w".into()])
            .candidates(&c)
            .unwrap_err();
        assert!(e.to_string().contains("tip.origin.w"), "{e}");
        for t in ["none", "lengths+offsets", "all", "a.origin.x,b.zero_offset"] {
            assert_eq!(t.parse::<Corrections>().unwrap().to_string(), t);
        }
        assert!("".parse::<Corrections>().is_err());
    }
}
