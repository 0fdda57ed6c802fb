//! `hips refit`: fit the camera models again, offline, from a recorded dataset (a `hips
//! calibrate` or `hips demo` run folder) with other settings — another fit set, a robust loss,
//! outlier rejection — and write the same report as `hips calibrate`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::dataset::{read_dataset, Phase};
use hips::estimate::{
    bundle_fit, static_fit, BundleOptions, Corrections, FitOptions, OutlierRejection, RobustLoss,
    Sample,
};
use hips::planner::Kinematics;
use nalgebra::Vector2;
use serde_json::json;

use super::calibrate::{rig_of_run, DATASET_FILE};
use crate::app::fit_report::write_fit_report;
use crate::app::kinematics_file::write_corrected_kinematics;
use crate::app::plan::{Plan, PLAN_FILE};
use crate::app::rig_settings::{fit_set, nominal_kinematics, nominal_models};

/// Refit camera models from a recorded dataset.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// The run folder holding `samples.jsonl` (and `plan.json`, naming the rig).
    #[arg(long)]
    pub data: PathBuf,
    /// What is fitted: all, extrinsics or linear (each camera alone, eq. 1), or bundle (both
    /// cameras and the rig's hips.corrections together; also writes kinematics.urdf)
    /// (default: the rig's hips.fit).
    #[arg(long)]
    pub fit: Option<String>,
    /// Loss on the residuals: squared (the paper), huber:K or cauchy:K (K in px).
    #[arg(long, default_value = "squared")]
    pub robust: String,
    /// Reject samples beyond median + K·1.4826·MAD of the residuals, then refit.
    #[arg(long, value_name = "K")]
    pub reject: Option<f64>,
    /// Also use the transition samples of On-Line approaches (default: preplan only).
    #[arg(long)]
    pub with_transition: bool,
    /// Rig file (default: the one named in the run's plan.json, else the built-in mock rig).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Where to write models and report (default: DATA/refit).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Parse `--robust`.
pub fn parse_loss(s: &str) -> Result<RobustLoss> {
    let (name, k) = match s.split_once(':') {
        Some((n, k)) => (n, Some(k)),
        None => (s, None),
    };
    let k_px = |k: Option<&str>| -> Result<f64> {
        let Some(k) = k else {
            bail!("--robust {s}: give the scale in px, e.g. {name}:1.5");
        };
        let v: f64 = k
            .parse()
            .with_context(|| format!("--robust {s}: '{k}' is not a number of px"))?;
        if !(v.is_finite() && v > 0.0) {
            bail!("--robust {s}: the scale must be a positive number of px");
        }
        Ok(v)
    };
    Ok(match name {
        "squared" if k.is_none() => RobustLoss::Squared,
        "huber" => RobustLoss::Huber { k_px: k_px(k)? },
        "cauchy" => RobustLoss::Cauchy { k_px: k_px(k)? },
        _ => bail!("--robust {s}: expected squared, huber:K or cauchy:K"),
    })
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let plan = if args.data.join(PLAN_FILE).exists() {
        Some(Plan::read(&args.data)?)
    } else {
        None
    };
    let loaded = rig_of_run(args.rig.as_deref(), plan.as_ref())?;
    let rig = &loaded.rig;
    let kinematics = nominal_kinematics(&loaded)?;
    let nominal = nominal_models(&loaded)?;
    let fit_name = args.fit.clone().unwrap_or_else(|| rig.hips.fit.clone());
    let bundle = fit_name == "bundle";
    let mut options = if bundle {
        FitOptions::default().with_fit_set(fit_set(&rig.hips.fit)?)
    } else {
        FitOptions::default().with_fit_set(fit_set(&fit_name)?)
    };
    options.loss = parse_loss(&args.robust)?;
    if let Some(k) = args.reject {
        if !(k.is_finite() && k > 0.0) {
            bail!("--reject {k}: must be a positive number of MADs");
        }
        options.outliers = Some(OutlierRejection {
            k,
            ..OutlierRejection::default()
        });
    }
    let path = args.data.join(DATASET_FILE);
    let records = read_dataset(&path)?;
    // Samples taken at different focus values cannot share one model.
    hips::dataset::single_focus(&records, &path)?;
    let mut samples: [Vec<Sample>; 2] = [Vec::new(), Vec::new()];
    let mut observations = Vec::new();
    let mut used = 0;
    for r in &records {
        let wanted = match r.phase {
            Phase::Preplan => true,
            Phase::Transition => args.with_transition,
            Phase::Backlash => false,
        };
        if !wanted {
            continue;
        }
        let p = kinematics
            .fiducial_position(&r.joints_rad)
            .with_context(|| format!("{}: record {}", path.display(), r.index))?;
        used += 1;
        observations.push(r.observation());
        for (k, px) in [r.left_px, r.right_px].into_iter().enumerate() {
            if let Some(q) = px {
                samples[k].push(Sample::new(p, Vector2::new(q[0], q[1])));
            }
        }
    }
    let fit = |k: usize| {
        static_fit(&samples[k], Some(&nominal[k]), &options).with_context(|| {
            format!(
                "fitting camera {k} to {} samples of {}",
                samples[k].len(),
                path.display()
            )
        })
    };
    let mut fits = [fit(0)?, fit(1)?];
    let out = args.out.clone().unwrap_or_else(|| args.data.join("refit"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut bundle_text = String::new();
    let mut bundle_doc = serde_json::Value::Null;
    if bundle {
        if args.robust != "squared" || args.reject.is_some() {
            bail!("--fit bundle: the bundle fit has a squared loss and no rejection");
        }
        let corrections: Corrections = rig.hips.corrections.parse()?;
        let mut bo = BundleOptions::with_corrections(&kinematics.chain, &corrections)?;
        bo.spec = options.spec;
        let b = bundle_fit(
            &kinematics.chain,
            &observations,
            [&fits[0].model, &fits[1].model],
            &bo,
        )
        .with_context(|| format!("bundle fit of {}", path.display()))?;
        // The samples of the report: the corrected chain's FK, the same pixels.
        for s in samples.iter_mut() {
            s.clear();
        }
        for o in &observations {
            let p = b.chain.fiducial_position(&o.joints)?;
            for (k, q) in o.pixels.iter().enumerate() {
                if let Some(q) = q {
                    samples[k].push(Sample::new(p, *q));
                }
            }
        }
        (bundle_doc, bundle_text) =
            write_corrected_kinematics(&out, &b, "hips refit --fit bundle")?;
        fits = b.fits.clone();
    }
    let extra = json!({
        "command": "refit",
        "rig": rig.name,
        "data": args.data.display().to_string(),
        "records_used": used,
        "fit": fit_name,
        "robust": args.robust,
        "reject_k": args.reject,
        "bundle": bundle_doc,
    });
    let what = format!("hips refit ({fit_name}, {})", args.robust);
    let (doc, mut text) = write_fit_report(&out, &what, &fits, &samples, extra)?;
    text.push_str(&bundle_text);
    if let Some(p) = &args.json {
        write_json(p, &doc)?;
    }
    println!(
        "hips refit of {} ({used} records) on '{}':\n{text}  wrote {}",
        path.display(),
        rig.name,
        out.display()
    );
    Ok(())
}

fn write_json(p: &Path, doc: &serde_json::Value) -> Result<()> {
    std::fs::write(p, serde_json::to_string_pretty(doc)?)
        .with_context(|| format!("writing {}", p.display()))
}
