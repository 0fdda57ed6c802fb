//! The corrected kinematics of a calibration: the bundle fit's chain written as
//! `kinematics.urdf` into the run folder, and its summary for the report (what was corrected,
//! by how much, and what the data could not carry).

use std::path::Path;

use anyhow::{Context, Result};
use hips::estimate::BundleResult;
use serde_json::{json, Value};

use super::rig_settings::KINEMATICS_FILE;

/// Write `bundle.chain` to `dir/kinematics.urdf`; returns the report's JSON and text parts.
pub fn write_corrected_kinematics(
    dir: &Path,
    bundle: &BundleResult,
    what: &str,
) -> Result<(Value, String)> {
    let path = dir.join(KINEMATICS_FILE);
    let names = &bundle.kinematic_names;
    let full = bundle.perturbation.to_vector();
    let mut lines = format!(
        "  bundle fit (cameras + kinematics): RMS {:.3} / {:.3} px; wrote {}\n",
        bundle.rms_px[0],
        bundle.rms_px[1],
        path.display()
    );
    let mut corrections = Vec::new();
    for (k, (name, &i)) in names.iter().zip(&bundle.kinematic_indices).enumerate() {
        let (value, sigma) = (full[i], bundle.kinematic_sigmas[k]);
        let (scale, unit) = if name.ends_with("zero_offset") {
            (1f64.to_degrees(), "deg")
        } else {
            (1000.0, "mm")
        };
        lines.push_str(&format!(
            "    {name}: {:+.3} ± {:.3} {unit}\n",
            value * scale,
            sigma * scale
        ));
        corrections.push(json!({"name": name, "value": value, "sigma": sigma}));
    }
    for d in &bundle.dropped {
        lines.push_str(&format!("    {} not estimated: {}\n", d.name, d.reason));
    }
    let c = &bundle.corners;
    let corner_warning = c.warning(bundle.rms_px[0].max(bundle.rms_px[1]));
    if c.views_fitted + c.views_unmatched > 0 {
        lines.push_str(&format!(
            "    tag corners: {} views fitted, {} unmatched{}\n",
            c.views_fitted,
            c.views_unmatched,
            c.rms_px
                .map(|r| format!(", RMS {r:.3} px"))
                .unwrap_or_default()
        ));
    }
    if let Some(w) = &corner_warning {
        tracing::warn!("bundle fit: {w}");
        lines.push_str(&format!("    warning: {w}\n"));
    }
    let comment = format!(
        "{what}: the nominal chain with the bundle fit's corrections applied (zero offsets folded \
         into the joint origins); RMS {:.3} / {:.3} px",
        bundle.rms_px[0], bundle.rms_px[1]
    );
    bundle
        .chain
        .write_urdf(&path, &comment)
        .with_context(|| format!("writing {}", path.display()))?;
    let doc = json!({
        "file": KINEMATICS_FILE,
        "rms_px": bundle.rms_px,
        "corrections": corrections,
        "dropped": bundle.dropped.iter().map(|d| json!({"name": d.name, "reason": d.reason})).collect::<Vec<_>>(),
        "condition_number": bundle.condition_number,
        "tag_corners": {
            "views_fitted": c.views_fitted,
            "views_unmatched": c.views_unmatched,
            "rms_px": c.rms_px,
            "warning": corner_warning,
        },
    });
    Ok((doc, lines))
}
