//! The `[arm]` table: a kinematic chain as a person writes it in TOML (a rig file embeds it).
//!
//! ```toml
//! [arm]
//! name = "paper-arm"
//! down = [0.0, 0.0, 1.0]        # world direction "below" (unit); default [0, 0, -1]
//! fiducial_m = [0.0, 0.0, 0.0]  # in the flange frame (m); default origin
//! tool_m = [0.0, 0.0, 0.0]      # in the flange frame (m); default origin
//! tool_axis = [1.0, 0.0, 0.0]   # in the flange frame; default +x
//!
//! [[arm.joints]]                # base to tip
//! name = "yaw"
//! xyz_m = [0.0, 0.0, 0.0]       # parent_from_joint translation (m); default 0
//! rpy_deg = [0.0, 0.0, 0.0]     # or rpy_rad; fixed-axis roll, pitch, yaw; default 0
//! axis = [0.0, 0.0, 1.0]        # rotation axis in the joint frame (required)
//! limits_deg = [-180.0, 180.0]  # or limits_rad (required; [-inf, inf] for continuous)
//! zero_offset_deg = 0.0         # or zero_offset_rad; default 0
//!
//! [arm.tip]                     # last_joint_from_flange
//! xyz_m = [0.10, 0.0, 0.0]
//! ```
//!
//! Angles may be given in degrees (`_deg`) or radians (`_rad`), never both; inside everything
//! is radians. Errors name the field as a path (`arm.joints[2].limits_deg`).

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::chain::{Chain, Joint, JointLimits};
use super::origin::Origin;
use crate::error::{HipsError, Result};

/// A fixed transform in TOML: translation (m) and roll, pitch, yaw in degrees or radians.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    /// Translation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xyz_m: Option<[f64; 3]>,
    /// Fixed-axis roll, pitch, yaw (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy_rad: Option<[f64; 3]>,
    /// Fixed-axis roll, pitch, yaw (deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy_deg: Option<[f64; 3]>,
}

/// One `[[arm.joints]]` entry: a revolute joint and the fixed transform placing it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    /// Joint name; default `joint<k>` (1-based).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `parent_from_joint` translation (m); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xyz_m: Option<[f64; 3]>,
    /// `parent_from_joint` roll, pitch, yaw (rad); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy_rad: Option<[f64; 3]>,
    /// `parent_from_joint` roll, pitch, yaw (deg); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy_deg: Option<[f64; 3]>,
    /// Rotation axis in the joint frame (required; normalised).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f64; 3]>,
    /// `[lower, upper]` limits of the commanded value (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits_rad: Option<[f64; 2]>,
    /// `[lower, upper]` limits of the commanded value (deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits_deg: Option<[f64; 2]>,
    /// Zero offset (rad), added to the commanded value; default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero_offset_rad: Option<f64>,
    /// Zero offset (deg); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero_offset_deg: Option<f64>,
}

/// The `[arm]` table. Every field is optional at the serde level so that a missing one is
/// reported by [`ArmConfig::to_chain`] with its full path.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Chain name; default `arm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// World direction "below" (unit); default `[0, 0, -1]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub down: Option<[f64; 3]>,
    /// Fiducial in the flange frame (m); default origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fiducial_m: Option<[f64; 3]>,
    /// Tool point in the flange frame (m); default origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_m: Option<[f64; 3]>,
    /// Tool axis in the flange frame; default `[1, 0, 0]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_axis: Option<[f64; 3]>,
    /// The joints, base to tip (required, at least one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<JointConfig>>,
    /// `last_joint_from_flange`; default identity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip: Option<OriginConfig>,
}

/// A TOML document holding an `[arm]` table among others.
#[derive(Debug, Deserialize)]
struct ArmDocument {
    arm: Option<ArmConfig>,
}

fn finite3(v: [f64; 3], field: &str) -> Result<Vector3<f64>> {
    for (i, c) in v.iter().enumerate() {
        if !c.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("{field}[{i}]"),
                value: *c,
            });
        }
    }
    Ok(Vector3::from(v))
}

/// One of an angle given in radians or degrees (never both), converted to radians.
fn angle_choice<const N: usize>(
    rad: Option<[f64; N]>,
    deg: Option<[f64; N]>,
    field: &str,
) -> Result<Option<[f64; N]>> {
    match (rad, deg) {
        (Some(_), Some(_)) => Err(HipsError::InvalidChain {
            field: format!("{field}_rad / {field}_deg"),
            reason: "give the angle in one unit only".into(),
        }),
        (Some(r), None) => Ok(Some(r)),
        (None, Some(d)) => Ok(Some(d.map(f64::to_radians))),
        (None, None) => Ok(None),
    }
}

fn origin_from(
    xyz: Option<[f64; 3]>,
    rpy_rad: Option<[f64; 3]>,
    rpy_deg: Option<[f64; 3]>,
    path: &str,
) -> Result<Origin> {
    let xyz = finite3(xyz.unwrap_or([0.0; 3]), &format!("{path}.xyz_m"))?;
    let unit = if rpy_deg.is_some() {
        "rpy_deg"
    } else {
        "rpy_rad"
    };
    let rpy = angle_choice(rpy_rad, rpy_deg, &format!("{path}.rpy"))?.unwrap_or([0.0; 3]);
    let rpy = finite3(rpy, &format!("{path}.{unit}"))?;
    Ok(Origin::new(xyz, rpy))
}

fn missing(field: String, what: &str) -> HipsError {
    HipsError::InvalidChain {
        field,
        reason: format!("missing: {what}"),
    }
}

impl JointConfig {
    fn to_joint(&self, k: usize, path: &str) -> Result<Joint> {
        let name = self
            .name
            .clone()
            .unwrap_or_else(|| format!("joint{}", k + 1));
        let origin = origin_from(self.xyz_m, self.rpy_rad, self.rpy_deg, path)?;
        let axis = self.axis.ok_or_else(|| {
            missing(
                format!("{path}.axis"),
                "the rotation axis, e.g. axis = [0, 0, 1]",
            )
        })?;
        let axis = finite3(axis, &format!("{path}.axis"))?;
        let lim_unit = if self.limits_deg.is_some() {
            "limits_deg"
        } else {
            "limits_rad"
        };
        let limits = angle_choice(self.limits_rad, self.limits_deg, &format!("{path}.limits"))?
            .ok_or_else(|| {
                missing(
                    format!("{path}.limits_deg"),
                    "joint limits as limits_deg or limits_rad = [lower, upper] ([-inf, inf] for a continuous joint)",
                )
            })?;
        let limits = JointLimits::new(limits[0], limits[1], &format!("{path}.{lim_unit}"))?;
        let off_unit = if self.zero_offset_deg.is_some() {
            "zero_offset_deg"
        } else {
            "zero_offset_rad"
        };
        let offset = angle_choice(
            self.zero_offset_rad.map(|v| [v]),
            self.zero_offset_deg.map(|v| [v]),
            &format!("{path}.zero_offset"),
        )?
        .map(|[v]| v)
        .unwrap_or(0.0);
        if !offset.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("{path}.{off_unit}"),
                value: offset,
            });
        }
        let joint = Joint::revolute(name, origin, axis, limits).map_err(|e| match e {
            HipsError::InvalidChain { reason, .. } => HipsError::InvalidChain {
                field: format!("{path}.axis"),
                reason,
            },
            other => other,
        })?;
        joint.with_zero_offset(offset)
    }
}

impl ArmConfig {
    /// The chain this table describes. `path` is the table's name in the document (`arm`),
    /// used in errors: `arm.joints[1].axis: missing: ...`.
    pub fn to_chain(&self, path: &str) -> Result<Chain> {
        let joints_cfg = self.joints.as_ref().ok_or_else(|| {
            missing(
                format!("{path}.joints"),
                "at least one [[arm.joints]] entry",
            )
        })?;
        if joints_cfg.is_empty() {
            return Err(missing(
                format!("{path}.joints"),
                "at least one [[arm.joints]] entry",
            ));
        }
        let joints = joints_cfg
            .iter()
            .enumerate()
            .map(|(k, j)| j.to_joint(k, &format!("{path}.joints[{k}]")))
            .collect::<Result<Vec<_>>>()?;
        let tip = match &self.tip {
            Some(t) => origin_from(t.xyz_m, t.rpy_rad, t.rpy_deg, &format!("{path}.tip"))?,
            None => Origin::identity(),
        };
        let prefix = |e: HipsError| match e {
            HipsError::InvalidChain { field, reason } => HipsError::InvalidChain {
                field: format!("{path}.{field}"),
                reason,
            },
            other => other,
        };
        let mut chain = Chain::new(
            self.name.clone().unwrap_or_else(|| "arm".into()),
            joints,
            tip,
        )
        .map_err(prefix)?;
        if let Some(v) = self.down {
            chain = chain
                .with_down(finite3(v, &format!("{path}.down"))?)
                .map_err(prefix)?;
        }
        if let Some(v) = self.fiducial_m {
            chain = chain.with_fiducial(finite3(v, &format!("{path}.fiducial_m"))?)?;
        }
        if let Some(v) = self.tool_m {
            chain = chain.with_tool(finite3(v, &format!("{path}.tool_m"))?)?;
        }
        if let Some(v) = self.tool_axis {
            chain = chain
                .with_tool_axis(finite3(v, &format!("{path}.tool_axis"))?)
                .map_err(prefix)?;
        }
        Ok(chain)
    }
}

impl From<&Chain> for ArmConfig {
    /// The table describing `chain`, angles in radians.
    fn from(chain: &Chain) -> Self {
        let joints = chain
            .joints()
            .iter()
            .map(|j| JointConfig {
                name: Some(j.name().to_string()),
                xyz_m: Some(j.origin().xyz.into()),
                rpy_rad: Some(j.origin().rpy.into()),
                rpy_deg: None,
                axis: Some(j.axis().into_inner().into()),
                limits_rad: Some([j.limits().lower, j.limits().upper]),
                limits_deg: None,
                zero_offset_rad: Some(j.zero_offset()),
                zero_offset_deg: None,
            })
            .collect();
        ArmConfig {
            name: Some(chain.name().to_string()),
            down: Some(chain.down().into_inner().into()),
            fiducial_m: Some((*chain.fiducial()).into()),
            tool_m: Some((*chain.tool()).into()),
            tool_axis: Some(chain.tool_axis().into_inner().into()),
            joints: Some(joints),
            tip: Some(OriginConfig {
                xyz_m: Some(chain.tip().xyz.into()),
                rpy_rad: Some(chain.tip().rpy.into()),
                rpy_deg: None,
            }),
        }
    }
}

impl From<Chain> for ArmConfig {
    fn from(chain: Chain) -> Self {
        ArmConfig::from(&chain)
    }
}

impl TryFrom<ArmConfig> for Chain {
    type Error = HipsError;
    fn try_from(cfg: ArmConfig) -> Result<Chain> {
        cfg.to_chain("arm")
    }
}

impl Serialize for Chain {
    /// Serialises as an [`ArmConfig`] table (angles in radians).
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        ArmConfig::from(self).serialize(s)
    }
}

impl<'de> Deserialize<'de> for Chain {
    /// Deserialises an [`ArmConfig`] table and validates it; the error message names the field.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let cfg = ArmConfig::deserialize(d)?;
        cfg.to_chain("arm").map_err(serde::de::Error::custom)
    }
}

/// 1-based line of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text.as_bytes()[..at.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

impl Chain {
    /// The chain of the `[arm]` table of a TOML document (other tables are ignored, so this
    /// reads the arm out of a whole rig file). Errors: [`HipsError::Toml`] with the line for
    /// syntax, unknown-field and type errors; [`HipsError::InvalidChain`] /
    /// [`HipsError::NotFinite`] naming the field (`arm.joints[2].axis`) for missing or invalid
    /// values.
    pub fn from_toml_str(text: &str) -> Result<Chain> {
        Self::from_toml_named(text, "string")
    }

    /// As [`from_toml_str`](Self::from_toml_str), reading the file at `path`.
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Chain> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| HipsError::ReadFile {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_named(&text, &path.display().to_string())
    }

    fn from_toml_named(text: &str, what: &str) -> Result<Chain> {
        let doc: ArmDocument = toml::from_str(text).map_err(|e| HipsError::Toml {
            what: what.to_string(),
            line: e.span().map(|s| line_of(text, s.start)),
            message: e.message().to_string(),
        })?;
        let cfg = doc
            .arm
            .ok_or_else(|| missing("arm".into(), "an [arm] table"))?;
        cfg.to_chain("arm")
    }

    /// The chain as a TOML document with one `[arm]` table (angles in radians).
    pub fn to_toml_string(&self) -> Result<String> {
        #[derive(Serialize)]
        struct Doc {
            arm: ArmConfig,
        }
        toml::to_string(&Doc {
            arm: ArmConfig::from(self),
        })
        .map_err(|e| HipsError::Toml {
            what: format!("chain `{}`", self.name()),
            line: None,
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[rig]
something = "else"

[arm]
name = "two"
down = [0.0, 0.0, 1.0]
fiducial_m = [0.01, 0.0, 0.0]

[[arm.joints]]
name = "a"
axis = [0.0, 0.0, 1.0]
limits_deg = [-90.0, 90.0]

[[arm.joints]]
name = "b"
xyz_m = [0.2, 0.0, 0.0]
rpy_deg = [0.0, 0.0, 90.0]
axis = [0.0, -1.0, 0.0]
limits_rad = [-1.0, 2.0]
zero_offset_deg = 10.0

[arm.tip]
xyz_m = [0.1, 0.0, 0.0]
"#;

    #[test]
    fn reads_a_table_among_others() {
        let c = Chain::from_toml_str(GOOD).unwrap();
        assert_eq!(c.dof(), 2);
        assert_eq!(c.name(), "two");
        let b = &c.joints()[1];
        assert!((b.limits().lower + 1.0).abs() < 1e-15);
        assert!((c.joints()[0].limits().upper - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((b.zero_offset() - 10f64.to_radians()).abs() < 1e-15);
        assert!((b.origin().rpy.z - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!(c.fiducial().x, 0.01);
        assert_eq!(c.down().z, 1.0);
    }

    #[test]
    fn toml_round_trip() {
        let c = Chain::from_toml_str(GOOD).unwrap();
        let text = c.to_toml_string().unwrap();
        let back = Chain::from_toml_str(&text).unwrap();
        assert_eq!(c, back);
    }

    fn err(text: &str) -> String {
        Chain::from_toml_str(text).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_field() {
        let no_axis = GOOD.replace("axis = [0.0, -1.0, 0.0]\n", "");
        let e = err(&no_axis);
        assert!(e.contains("arm.joints[1].axis"), "{e}");

        let no_limits = GOOD.replace("limits_deg = [-90.0, 90.0]\n", "");
        let e = err(&no_limits);
        assert!(e.contains("arm.joints[0].limits"), "{e}");

        let both = GOOD.replace(
            "limits_rad = [-1.0, 2.0]",
            "limits_rad = [-1.0, 2.0]\nlimits_deg = [1.0, 2.0]",
        );
        let e = err(&both);
        assert!(
            e.contains("arm.joints[1].limits_rad / arm.joints[1].limits_deg"),
            "{e}"
        );

        let reversed = GOOD.replace("limits_rad = [-1.0, 2.0]", "limits_rad = [2.0, -1.0]");
        let e = err(&reversed);
        assert!(e.contains("arm.joints[1].limits_rad"), "{e}");

        let nan = GOOD.replace("xyz_m = [0.2, 0.0, 0.0]", "xyz_m = [0.2, nan, 0.0]");
        let e = err(&nan);
        assert!(e.contains("arm.joints[1].xyz_m[1]"), "{e}");

        let zero_axis = GOOD.replace("axis = [0.0, -1.0, 0.0]", "axis = [0.0, 0.0, 0.0]");
        let e = err(&zero_axis);
        assert!(e.contains("arm.joints[1].axis"), "{e}");

        let bad_down = GOOD.replace("down = [0.0, 0.0, 1.0]", "down = [0.0, 0.0, 0.0]");
        let e = err(&bad_down);
        assert!(e.contains("arm.down"), "{e}");

        // Unknown and mistyped fields: the parser names the key and the line.
        let typo = GOOD.replace("limits_rad = [-1.0, 2.0]", "limit_rad = [-1.0, 2.0]");
        let e = Chain::from_toml_str(&typo).unwrap_err();
        match &e {
            HipsError::Toml { line, message, .. } => {
                assert!(message.contains("limit_rad"), "{message}");
                assert_eq!(*line, Some(20), "{e}");
            }
            other => panic!("{other}"),
        }
        let mistyped = GOOD.replace("xyz_m = [0.1, 0.0, 0.0]", "xyz_m = \"far\"");
        let e = Chain::from_toml_str(&mistyped).unwrap_err();
        assert!(matches!(e, HipsError::Toml { line: Some(24), .. }), "{e}");

        let e = err("[rig]\nx = 1\n");
        assert!(e.contains("arm"), "{e}");
        let e = err("[arm]\nname = \"x\"\n");
        assert!(e.contains("arm.joints"), "{e}");
    }

    #[test]
    fn continuous_joint_with_infinite_limits() {
        let t = GOOD.replace("limits_deg = [-90.0, 90.0]", "limits_deg = [-inf, inf]");
        let c = Chain::from_toml_str(&t).unwrap();
        assert_eq!(c.joints()[0].limits(), &JointLimits::unlimited());
        let back = Chain::from_toml_str(&c.to_toml_string().unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn chain_deserialises_inside_another_struct() {
        #[derive(Deserialize)]
        struct Rig {
            arm: Chain,
        }
        let rig: Rig =
            toml::from_str(GOOD.split("[rig]\nsomething = \"else\"\n").nth(1).unwrap()).unwrap();
        assert_eq!(rig.arm.dof(), 2);
        let bad = GOOD.replace("axis = [0.0, 0.0, 1.0]\n", "");
        let e = toml::from_str::<Rig>(bad.split("something = \"else\"\n").nth(1).unwrap())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("arm.joints[0].axis"), "{e}");
    }
}
