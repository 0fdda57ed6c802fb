//! `hips backlash`: the backlash characterisation run ([`hips::backlash_run`]) on a rig — each
//! joint brought to a set of angles from both directions while the others hold, the fiducial
//! measured with the cameras through the HIPS models, the encoders read — reported per joint
//! in degrees with its uncertainty, with a hysteresis plot.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::backlash::{Approach, BacklashStop};
use hips::backlash_run::{run_backlash, BacklashPlan, BacklashRun};
use hips::hardware::Arm;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use crate::app::hardware::{open_rig, OpenOptions};
use crate::app::mock_rig::rig_or_default;
use crate::app::motion::{confirm_motion, load_models};
use crate::plot::{draw_legend, plot_err, write_png, PALETTE};
use crate::rig::LoadedRig;

/// Measure each joint's backlash with the cameras.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Rig file (default: the built-in mock rig, rigs/mock.toml).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial port of the servo bus, overriding the rig's `arm.port` (e.g. the link of
    /// `hips mock-servo`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Folder with fitted models (`hips calibrate --out`); default: the rig's nominal models
    /// (their errors mostly cancel between the two approach directions).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Joints to test (chain indices, comma separated; default: all).
    #[arg(long, value_delimiter = ',')]
    pub joints: Option<Vec<usize>>,
    /// Test angles as offsets from the hold pose (deg, comma separated).
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "-6,-2,2,6"
    )]
    pub angles_deg: Vec<f64>,
    /// How far past each test angle the joint goes before coming back (deg); more than the
    /// backlash.
    #[arg(long, default_value_t = 2.0)]
    pub overshoot_deg: f64,
    /// The pose the other joints hold (deg, one per joint; default: where the arm is).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub hold_deg: Option<Vec<f64>>,
    /// Captures averaged at each stop.
    #[arg(long, default_value_t = 3)]
    pub captures: usize,
    /// Write the hysteresis plot (PNG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the result as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Do not ask before moving a real arm.
    #[arg(long)]
    pub yes: bool,
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let loaded: LoadedRig = rig_or_default(args.rig.as_deref())?;
    let hw = open_rig(
        &loaded,
        &OpenOptions {
            port: args.port.clone(),
            ..OpenOptions::default()
        },
    )?;
    let real = hw.is_real_arm();
    let description = hw.description.clone();
    let pixel_sigma_px = loaded.rig.hips.pixel_sigma_px;
    let (mut hips, _truth) = hw.into_loop();
    let models_note = match &args.models {
        Some(dir) => {
            let models = load_models(dir)?;
            hips = hips.with_nominal_models(models);
            format!("models from {}", dir.display())
        }
        None => "the rig's nominal models".to_string(),
    };
    let dof = hips.arm.joint_count();
    let hold_rad = match &args.hold_deg {
        Some(h) => h.iter().map(|d| d.to_radians()).collect(),
        None => hips
            .arm
            .read_joints()
            .context("reading the joints for the hold pose")?,
    };
    let joints = args.joints.clone().unwrap_or_else(|| (0..dof).collect());
    let plan = BacklashPlan {
        joints,
        hold_rad,
        offsets_rad: args.angles_deg.iter().map(|d| d.to_radians()).collect(),
        overshoot_rad: args.overshoot_deg.to_radians(),
        pixel_sigma_px: if pixel_sigma_px > 0.0 {
            pixel_sigma_px
        } else {
            0.1
        },
        captures_per_stop: args.captures,
    };
    if real {
        let largest =
            args.angles_deg.iter().map(|a| a.abs()).fold(0.0, f64::max) + args.overshoot_deg;
        confirm_motion(
            &format!(
                "backlash run: joints {:?}, each up to {largest:.1}° either side of the hold pose \
                 {:?} deg",
                plan.joints,
                plan.hold_rad
                    .iter()
                    .map(|r| (r.to_degrees() * 10.0).round() / 10.0)
                    .collect::<Vec<_>>()
            ),
            args.yes,
        )?;
    }
    let total = plan.joints.len() * plan.offsets_rad.len() * 2;
    let progress = ProgressBar::new(total as u64);
    if let Ok(style) = ProgressStyle::with_template("backlash [{bar:30}] {pos}/{len} stops") {
        progress.set_style(style.progress_chars("=> "));
    }
    let result = run_backlash(&mut hips, &plan, |_| progress.inc(1));
    progress.finish_and_clear();
    if result.is_err() && crate::app::signals::interrupted() {
        return Err(crate::app::signals::stopped(
            &mut hips.arm,
            "The backlash run was cut short; nothing was written.",
        ));
    }
    let run = result.context("backlash run")?;

    println!(
        "hips backlash on '{}' ({description}), through {models_note}",
        loaded.rig.name
    );
    println!(
        "  {} stops ({} without the fiducial in both images), overshoot {:.2}°",
        run.stops.len(),
        run.misses,
        args.overshoot_deg
    );
    for j in &run.joints {
        println!(
            "  joint {}: backlash {:.3}° ± {:.3}° (cameras {:.3}°, encoder {:.3}°; {} angles)",
            j.joint,
            j.backlash_deg,
            j.backlash_sigma_deg,
            j.camera_hysteresis_deg,
            j.encoder_hysteresis_deg,
            j.pairs
        );
    }
    if let Some(p) = &args.plot {
        hysteresis_plot(p, &run, &loaded.rig.name)?;
        println!("  wrote {}", p.display());
    }
    if let Some(p) = &args.json {
        let doc = json!({
            "rig": loaded.rig.name,
            "models": models_note,
            "plan": {
                "joints": plan.joints,
                "hold_deg": plan.hold_rad.iter().map(|r| r.to_degrees()).collect::<Vec<_>>(),
                "angles_deg": args.angles_deg,
                "overshoot_deg": args.overshoot_deg,
            },
            "joints": run.joints,
            "stops": run.stops,
            "misses": run.misses,
        });
        std::fs::write(p, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if run.misses * 2 > run.stops.len() {
        bail!(
            "the fiducial was not seen at {} of {} stops: choose a hold pose where both cameras \
             see it (--hold-deg)",
            run.misses,
            run.stops.len()
        );
    }
    Ok(())
}

/// One panel per joint: camera-measured angle minus commanded (deg) against the commanded
/// angle (deg), both approach directions, and the encoder's (crosses) for comparison.
fn hysteresis_plot(path: &std::path::Path, run: &BacklashRun, rig: &str) -> Result<()> {
    use plotters::prelude::*;
    let n = run.joints.len().max(1);
    write_png(path, (900, 260 * n as u32), |root| {
        let panels = root.split_evenly((n, 1));
        let up = PALETTE[1];
        let down = PALETTE[0];
        for (panel, jb) in panels.iter().zip(&run.joints) {
            let stops: Vec<_> = run.stops.iter().filter(|s| s.joint == jb.joint).collect();
            let point =
                |s: &BacklashStop, v: f64| (s.goal_rad.to_degrees(), (v - s.goal_rad).to_degrees());
            let all: Vec<(f64, f64)> = stops
                .iter()
                .flat_map(|s| {
                    [
                        s.measured_rad.map(|m| point(s, m)),
                        Some(point(s, s.encoder_rad)),
                    ]
                })
                .flatten()
                .collect();
            let lo = |f: fn(&(f64, f64)) -> f64| all.iter().map(f).fold(f64::MAX, f64::min);
            let hi = |f: fn(&(f64, f64)) -> f64| all.iter().map(f).fold(f64::MIN, f64::max);
            let (x0, x1, y0, y1) = (lo(|p| p.0), hi(|p| p.0), lo(|p| p.1), hi(|p| p.1));
            let (x0, x1) = if x0 < x1 {
                (x0 - 1.0, x1 + 1.0)
            } else {
                (-1.0, 1.0)
            };
            let pad = ((y1 - y0) * 0.15).max(0.05);
            let (y0, y1) = if y0 <= y1 {
                (y0 - pad, y1 + pad)
            } else {
                (-0.5, 0.5)
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!(
                        "{rig}: joint {} backlash {:.3}° ± {:.3}°",
                        jb.joint, jb.backlash_deg, jb.backlash_sigma_deg
                    ),
                    ("sans-serif", 18),
                )
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_err("axes"))?;
            chart
                .configure_mesh()
                .x_desc("commanded angle (deg)")
                .y_desc("angle − commanded (deg)")
                .draw()
                .map_err(plot_err("mesh"))?;
            for (approach, color, name, enc_name) in [
                (
                    Approach::Up,
                    up,
                    "cameras, from below",
                    "encoder, from below",
                ),
                (
                    Approach::Down,
                    down,
                    "cameras, from above",
                    "encoder, from above",
                ),
            ] {
                let mut pts: Vec<(f64, f64)> = stops
                    .iter()
                    .filter(|s| s.approach == approach)
                    .filter_map(|s| s.measured_rad.map(|m| point(s, m)))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(plot_err(name))?
                    .label(name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
                    .map_err(plot_err(name))?;
                let enc: Vec<(f64, f64)> = stops
                    .iter()
                    .filter(|s| s.approach == approach)
                    .map(|s| point(s, s.encoder_rad))
                    .collect();
                chart
                    .draw_series(
                        enc.into_iter()
                            .map(|p| Cross::new(p, 4, color.stroke_width(1))),
                    )
                    .map_err(plot_err(enc_name))?
                    .label(enc_name)
                    .legend(move |(x, y)| Cross::new((x + 10, y), 4, color.stroke_width(1)));
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    })
}
