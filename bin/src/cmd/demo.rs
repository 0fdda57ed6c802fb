//! `hips demo`: the whole method on the mock rig, no hardware and no arguments needed —
//! flight standard, preplan + Static HIPS, On-Line HIPS to one target; prints what it
//! achieved and writes a run folder (models, dataset, summary).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::camera::ModelFile;
use hips::dataset::DatasetWriter;
use hips::planner::Kinematics;
use indicatif::{ProgressBar, ProgressStyle};
use mock_hw::oracle::inside_image;
use mock_hw::render::RayModel;
use mock_hw::study::paper_target_grid;
use serde_json::json;

use crate::app::fit_report::residual_plot;
use crate::app::hardware::{open_rig, OpenOptions, RigCameras};
use crate::app::mock_rig::rig_or_default;
use crate::app::plan::{make_plan, plan_settings};
use crate::app::session::{recording_observer, run_demo, RecordState, SessionResult};
use crate::rig::{CameraDriver, LoadedRig};

/// Run the HIPS method end to end on the simulated rig.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Rig file (default: the built-in mock rig, rigs/mock.toml). Must use the mock drivers.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial port of the servo bus, overriding the rig's `arm.port` (e.g. the link of
    /// `hips mock-servo`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Run folder (default: runs/demo-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Target: index into the paper's 60-point grid (default: a reachable one near the middle).
    #[arg(long)]
    pub target: Option<usize>,
    /// Use the oracle (projected points + noise) instead of rendered images, whatever the rig
    /// says.
    #[arg(long)]
    pub oracle: bool,
    /// Preplan candidates drawn from the Halton sequence.
    #[arg(long, default_value_t = 20_000)]
    pub candidates: usize,
}

fn write_models(dir: &Path, prefix: &str, r: &[hips::camera::CameraModel; 2]) -> Result<()> {
    for (model, side) in r.iter().zip(["left", "right"]) {
        let path = dir.join(format!("{prefix}-{side}.cahvor"));
        let mut file = ModelFile::new(model.clone());
        file.comment = vec![format!(
            "hips demo: {prefix} HIPS model, {side} camera, metres"
        )];
        file.write(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn summary(
    r: &SessionResult,
    rig_name: &str,
    grid_index: usize,
    sensor: &str,
) -> serde_json::Value {
    json!({
        "rig": rig_name,
        "sensor": sensor,
        "grid_index": grid_index,
        "target_m": [r.target_m.x, r.target_m.y, r.target_m.z],
        "estimate_m": [r.estimate_m.x, r.estimate_m.y, r.estimate_m.z],
        "final_error_mm": r.final_error_mm,
        "static_error_mm": r.static_error_mm,
        "flight_standard_error_mm": r.flight_standard_error_mm,
        "static_rms_px": r.static_rms_px,
        "online_rms_px": r.online_rms_px,
        "preplan_poses": r.preplan_poses,
        "preplan_samples": r.preplan_samples,
        "transition_samples": r.transition_samples,
        "predicted_sigma_mm": r.predicted_sigma_mm,
        "fiducial_error_rms_px": r.fiducial_error_rms_px,
    })
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let loaded: LoadedRig = rig_or_default(args.rig.as_deref())?;
    let rig = &loaded.rig;
    if rig.cameras.driver != CameraDriver::Mock {
        bail!(
            "rig '{}': the demo needs the simulated cameras (cameras.driver = \"mock\"; the arm \
             may be mock or dynamixel); use `hips calibrate` and `hips move` on real cameras",
            rig.name
        );
    }
    let hw = open_rig(
        &loaded,
        &OpenOptions {
            force_oracle: args.oracle,
            port: args.port.clone(),
        },
    )?;
    let oracle = matches!(hw.cameras, RigCameras::Oracle(_));
    let truth = hw
        .truth
        .clone()
        .context("a mock rig without simulator truth")?;
    let tool_pitch = std::f64::consts::FRAC_PI_4;

    // The target: a paper grid point both arms reach and both truth cameras see.
    let grid = paper_target_grid();
    let usable = |i: usize| {
        grid.get(i).is_some_and(|t| {
            hw.kinematics
                .inverse(t, None, &[0.0, -0.3, 1.2, 0.3])
                .is_ok()
                && truth.arm.ik(t, tool_pitch, true).is_ok()
                && truth.cameras.iter().all(|c| {
                    c.pixel(t)
                        .is_some_and(|q| inside_image(&q, c.image_size(), 0.0))
                })
        })
    };
    let grid_index = match args.target {
        Some(i) if usable(i) => i,
        Some(i) => {
            bail!("grid target {i} is not in 0..60, out of reach or not seen by both cameras")
        }
        None => (0..grid.len())
            .map(|k| (grid.len() / 2 + k) % grid.len())
            .find(|i| usable(*i))
            .context("no grid target is reachable and visible")?,
    };
    let target = grid[grid_index];
    // What a person clicking the target in both images gives: its truth projection.
    let cue = match (
        truth.cameras[0].pixel(&target),
        truth.cameras[1].pixel(&target),
    ) {
        (Some(l), Some(r)) => [l, r],
        _ => bail!("target {grid_index} does not project into both cameras"),
    };

    let out = match &args.out {
        Some(d) => d.clone(),
        None => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from(format!("runs/demo-{secs}"))
        }
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let writer = DatasetWriter::create(&out.join("samples.jsonl"))?;

    // The simulated fiducial is the tag plate with the oracle too: the same poses either way.
    let settings = plan_settings(
        true,
        rig.hips.preplan_poses,
        args.candidates,
        rig.fiducial.size_mm / 1000.0,
    );
    let poses: Vec<Vec<f64>> =
        make_plan(&hw.kinematics, &hw.nominal_models, &hw.safety, &settings)?
            .into_iter()
            .map(|p| p.0)
            .collect();
    let progress = ProgressBar::new((poses.len() + rig.hips.transition_steps) as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} samples") {
        progress.set_style(style.progress_chars("=> "));
    }
    progress.set_message(if oracle { "oracle" } else { "rendering" });
    let started = std::time::Instant::now();
    let observer = recording_observer(writer, progress.clone(), RecordState::default(), None);
    let (mut hips_loop, _) = hw.into_loop();
    let result = match run_demo(&mut hips_loop, &truth, &poses, &target, &cue, observer) {
        Ok(r) => r,
        Err(_) if crate::app::signals::interrupted() => {
            return Err(crate::app::signals::stopped(
                &mut hips_loop.arm,
                &format!("The samples so far are in {}.", out.display()),
            ))
        }
        Err(e) => return Err(e),
    };
    progress.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();

    write_models(&out, "static", &result.static_models)?;
    write_models(&out, "online", &result.online_models)?;
    if let Some(fits) = hips_loop.fits() {
        let samples = hips_loop.samples_of(hips_loop.preplan())?;
        for (k, side) in ["left", "right"].into_iter().enumerate() {
            residual_plot(
                &out.join(format!("static-residuals-{side}.png")),
                &format!("hips demo: Static HIPS, {side} camera, observed vs predicted"),
                &samples[k],
                &fits[k],
            )?;
        }
    }
    let sensor_name = if oracle {
        "oracle"
    } else {
        "rendered+apriltag"
    };
    let mut doc = summary(&result, &rig.name, grid_index, sensor_name);
    doc["rig_file"] = json!(loaded
        .path
        .as_ref()
        .map_or("built-in rigs/mock.toml".to_string(), |p| p
            .display()
            .to_string()));
    doc["run_dir"] = json!(out.display().to_string());
    doc["elapsed_s"] = json!(elapsed_s);
    let text = serde_json::to_string_pretty(&doc)?;
    let summary_path = out.join("summary.json");
    std::fs::write(&summary_path, &text)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    if let Some(p) = &args.json {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }

    println!(
        "hips demo on '{}' ({sensor_name}), target {grid_index} at ({:.3}, {:.3}, {:.3}) m",
        rig.name, target.x, target.y, target.z
    );
    println!(
        "  preplan: {}/{} poses seen; static RMS {:.3} / {:.3} px",
        result.preplan_samples,
        result.preplan_poses,
        result.static_rms_px[0],
        result.static_rms_px[1]
    );
    println!(
        "  on-line: {} transition samples; RMS {:.3} / {:.3} px",
        result.transition_samples, result.online_rms_px[0], result.online_rms_px[1]
    );
    println!(
        "  fiducial found {:.3} / {:.3} px RMS from its truth projection (known to the mock only)",
        result.fiducial_error_rms_px[0], result.fiducial_error_rms_px[1]
    );
    println!(
        "  terminal error: flight standard {:.2} mm, static {:.2} mm, on-line {:.2} mm",
        result.flight_standard_error_mm, result.static_error_mm, result.final_error_mm
    );
    println!(
        "  predicted precision (RSS 1σ): {:.2} mm",
        result.predicted_sigma_mm
    );
    println!("  wrote {} ({elapsed_s:.1} s)", out.display());
    Ok(())
}
