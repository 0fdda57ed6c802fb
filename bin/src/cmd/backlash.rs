//! `hips backlash`: the backlash characterisation run ([`hips::backlash_run`]) on a rig — each
//! joint at its own hold pose, chosen where its motion shows most in both cameras
//! ([`hips::backlash_plan`]), brought to a set of angles from both directions while the others
//! hold, the fiducial's corners triangulated through the HIPS models, the encoders read —
//! reported per joint in degrees and in mm at the tool with its uncertainty, or as not
//! observable with the reason, with a hysteresis plot.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::backlash::{Approach, BacklashStatus, BacklashStop, JointBacklash};
use hips::backlash_plan::{
    expected_duration_s, plan_backlash, route_tests, PlanRequest, TagGeometry,
};
use hips::backlash_run::{run_backlash, BacklashPlan, BacklashRun};
use hips::hardware::Arm;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use serde_json::json;

use crate::app::hardware::{guard_limits, open_rig, OpenOptions, RigCameras};
use crate::app::mock_rig::rig_or_default;
use crate::app::motion::{confirm_motion, load_models};
use crate::app::plan::{make_plan, plan_settings, pose_in_view};
use crate::app::recording;
use crate::plot::{draw_legend, plot_err, write_png, PALETTE};
use crate::rig::{ArmDriver, FiducialKind, LoadedRig};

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
    /// One pose every joint's test holds (deg, one per joint). Default: for each joint, the
    /// pose of the rig's preplan where that joint's motion shows most in both cameras.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub hold_deg: Option<Vec<f64>>,
    /// Captures averaged at each stop; default: as many as the target σ asks for, between
    /// `--min-captures` and `--max-captures`.
    #[arg(long)]
    pub captures: Option<usize>,
    /// Fewest captures per stop (≥ 2 lets the run measure the detections' own scatter).
    #[arg(long, default_value_t = 3)]
    pub min_captures: usize,
    /// Most captures per stop.
    #[arg(long, default_value_t = 20)]
    pub max_captures: usize,
    /// The σ of each joint's backlash to plan for (deg).
    #[arg(long, default_value_t = 0.02)]
    pub target_sigma_deg: f64,
    /// A joint whose σ comes out above this (deg) is reported as not observable.
    #[arg(long, default_value_t = 0.1)]
    pub max_sigma_deg: f64,
    /// σ of one detection (px) for the plan's prediction; default: the rig's
    /// `[hips] pixel_sigma_px`. The result uses the scatter the run measures.
    #[arg(long)]
    pub pixel_sigma_px: Option<f64>,
    /// Write the hysteresis plot (PNG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the result as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Do not ask before moving a real arm.
    #[arg(long)]
    pub yes: bool,
    /// Also record the run as MCAP with ROS 2 messages (see docs/ros.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

/// The backlash a servo's data sheet gives (deg), where known: ROBOTIS X-series 0.25°,
/// Feetech STS3215 ≤ 0.5°.
pub fn servo_backlash_spec_deg(model: &str) -> Option<f64> {
    match model.to_ascii_lowercase().as_str() {
        "xm430-w350" | "xm540-w270" | "xh430-w350" | "xl430-w250" => Some(0.25),
        "sts3215" => Some(0.5),
        _ => None,
    }
}

/// What the encoder's share of the hysteresis says about where the play sits.
fn encoder_meaning(j: &JointBacklash) -> &'static str {
    let sigma = j.backlash_sigma_deg.max(0.005);
    if j.encoder_hysteresis_deg.abs() <= 3.0 * sigma {
        "the encoder does not see it: the play sits after the encoder (a motor-side encoder, \
         or play in the horn and brackets), so the joint readings miss it"
    } else if j.backlash_deg.abs() <= 3.0 * sigma {
        "the encoder sees all of it: an output-side encoder inside the loop, the readings \
         already carry it"
    } else {
        "the encoder sees part of it: the rest sits after the encoder"
    }
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let loaded: LoadedRig = rig_or_default(args.rig.as_deref())?;
    let rig = loaded.rig.clone();
    let mut hw = open_rig(
        &loaded,
        &OpenOptions {
            port: args.port.clone(),
            ..OpenOptions::default()
        },
    )?;
    let real = hw.is_real_arm();
    let description = hw.description.clone();
    let pixel_sigma_px = args
        .pixel_sigma_px
        .unwrap_or(if rig.hips.pixel_sigma_px > 0.0 {
            rig.hips.pixel_sigma_px
        } else {
            0.1
        });
    let rendered_tag = matches!(hw.cameras, RigCameras::Mock(_) | RigCameras::Oracle(_));
    let settings = plan_settings(rendered_tag, 40, 8000, rig.fiducial.size_mm / 1000.0)
        .with_tag_normal(rig.fiducial.normal)
        .with_backlash_takeup(rig.hips.backlash_takeup_deg.to_radians());
    let working: Vec<Vec<f64>> = make_plan(
        &hw.kinematics,
        &hw.nominal_models,
        &hw.safety,
        &settings,
        None,
    )
    .context("choosing the candidate hold poses (the rig's preplan)")?
    .into_iter()
    .map(|p| p.0)
    .collect();
    let models = match &args.models {
        Some(dir) => load_models(dir)?,
        None => hw.nominal_models.clone(),
    };
    let models_note = match &args.models {
        Some(dir) => format!("models from {}", dir.display()),
        None => "the rig's nominal models".to_string(),
    };
    let dof = hw.kinematics.chain.dof();
    let candidates = match &args.hold_deg {
        Some(h) => vec![h.iter().map(|d| d.to_radians()).collect::<Vec<f64>>()],
        None => working.clone(),
    };
    // A tag's corners (the rendering cameras' detector and the oracle cameras both give them).
    let tag = match (rig.fiducial.kind, settings.facing) {
        (FiducialKind::Apriltag, Some((n, _))) => Some(TagGeometry {
            side_m: rig.fiducial.size_mm / 1000.0,
            normal_flange: Vector3::new(n[0], n[1], n[2]),
        }),
        _ => None,
    };
    let (min_captures, max_captures) = match args.captures {
        Some(n) => (n, n),
        None => (args.min_captures, args.max_captures),
    };
    let request = PlanRequest {
        joints: args.joints.clone().unwrap_or_else(|| (0..dof).collect()),
        offsets_rad: args.angles_deg.iter().map(|d| d.to_radians()).collect(),
        overshoot_rad: args.overshoot_deg.to_radians(),
        pixel_sigma_px,
        target_sigma_deg: args.target_sigma_deg,
        captures: (min_captures, max_captures),
        tag,
    };
    let in_view = |q: &[f64]| {
        hw.kinematics.chain.check_limits(q).is_ok()
            && pose_in_view(&hw.kinematics, &models, &hw.safety, &settings, q).is_some()
    };
    let mut tests = plan_backlash(
        &hw.kinematics,
        &models,
        &candidates,
        &working,
        in_view,
        &request,
    )
    .context("planning the backlash run")?;
    // The moves between hold poses (and to the first from where the arm stands) are long; where
    // a straight one would leave the [safety] box, go through the preplan's poses instead.
    let start = hw
        .arm
        .read_joints()
        .context("reading the arm's joints before the backlash run")?;
    let guard = guard_limits(&hw.kinematics, &hw.safety);
    route_tests(&mut tests, &start, &working, |a, b| {
        guard.check_path(&hw.kinematics, a, b).is_ok()
    })
    .context("planning the moves between the backlash hold poses")?;
    let plan = BacklashPlan {
        tests,
        offsets_rad: request.offsets_rad.clone(),
        overshoot_rad: request.overshoot_rad,
        pixel_sigma_px,
        max_sigma_deg: args.max_sigma_deg,
    };
    let speed_rad_s = rig.arm.profile_velocity_deg_s.max(1.0).to_radians();
    let capture_s = if real {
        1.0 / f64::from(rig.cameras.fps.max(1))
    } else {
        0.1
    };
    let (moves, captures, seconds) = expected_duration_s(
        &plan.tests,
        &plan.offsets_rad,
        plan.overshoot_rad,
        speed_rad_s,
        0.3,
        capture_s,
    );
    println!(
        "hips backlash on '{}' ({description}), through {models_note}",
        rig.name
    );
    println!(
        "  plan: {} stops, {moves} moves, {captures} captures; about {:.0} s on the arm at \
         {:.0}°/s (prediction at {pixel_sigma_px} px per detection)",
        plan.tests.len() * plan.offsets_rad.len() * 2,
        seconds,
        speed_rad_s.to_degrees()
    );
    for t in &plan.tests {
        println!(
            "  joint {}: hold {:?} deg{}, {} captures per stop, predicted σ {:.3}°{}",
            t.joint,
            t.hold_rad
                .iter()
                .map(|r| (r.to_degrees() * 10.0).round() / 10.0)
                .collect::<Vec<_>>(),
            match t.via_rad.len() {
                0 => String::new(),
                n => format!(
                    " (reached through {n} preplan poses: the straight move leaves the box)"
                ),
            },
            t.captures,
            t.predicted_sigma_deg,
            if t.predicted_sigma_deg > args.max_sigma_deg {
                " — above the limit: expect 'not observable'"
            } else {
                ""
            }
        );
    }
    if real {
        let largest =
            args.angles_deg.iter().map(|a| a.abs()).fold(0.0, f64::max) + args.overshoot_deg;
        confirm_motion(
            &format!(
                "backlash run: joints {:?}, each from its hold pose above and up to {largest:.1}° \
                 either side of it, about {seconds:.0} s",
                plan.tests.iter().map(|t| t.joint).collect::<Vec<_>>()
            ),
            args.yes,
        )?;
    }
    let (hw, recorder) = recording::attach_if(hw, args.record.as_deref())?;
    if let (Some(r), Some(_)) = (&recorder, &args.models) {
        r.camera_models(&models);
    }
    let (mut hips, _truth) = hw.into_loop();
    hips = hips.with_nominal_models(models);
    let progress = ProgressBar::new((plan.tests.len() * plan.offsets_rad.len() * 2) as u64);
    if let Ok(style) = ProgressStyle::with_template("backlash [{bar:30}] {pos}/{len} stops") {
        progress.set_style(style.progress_chars("=> "));
    }
    let result = run_backlash(&mut hips, &plan, |_| progress.inc(1));
    progress.finish_and_clear();
    if result.is_err() && crate::app::signals::interrupted() {
        // Dropping the recorder finishes the MCAP up to here.
        drop(recorder);
        return Err(crate::app::signals::stopped(
            &mut hips.arm,
            "The backlash run was cut short; nothing was written.",
        ));
    }
    let run = result.context("backlash run")?;
    recording::finish(recorder)?;
    let position = hips.arm.read_joints().ok();

    println!(
        "  {} stops ({} without the fiducial in both images), overshoot {:.2}°; detections \
         scatter {}",
        run.stops.len(),
        run.misses,
        args.overshoot_deg,
        run.measured_pixel_sigma_px.map_or(
            "not measured (one capture per stop)".to_string(),
            |s| format!("{s:.3} px")
        )
    );
    for j in &run.joints {
        let spec = match rig.arm.driver {
            ArmDriver::Mock => None,
            _ => rig
                .arm
                .joints
                .get(j.joint)
                .and_then(|s| servo_backlash_spec_deg(&s.model).map(|d| (s.model.clone(), d))),
        };
        let spec_text = spec.map_or(String::new(), |(m, d)| format!("; {m} specification {d}°"));
        match &j.status {
            BacklashStatus::Measured => {
                let tool = match (j.at_tool_mm, j.at_tool_sigma_mm) {
                    (Some(mm), Some(s)) => format!(", {mm:.2} ± {s:.2} mm at the tool"),
                    _ => String::new(),
                };
                println!(
                    "  joint {}: backlash {:.3}° ± {:.3}°{tool} (cameras {:.3}°, encoder {:.3}°; \
                     {} angles{spec_text})",
                    j.joint,
                    j.backlash_deg,
                    j.backlash_sigma_deg,
                    j.camera_hysteresis_deg,
                    j.encoder_hysteresis_deg,
                    j.pairs
                );
                println!("           {}", encoder_meaning(j));
            }
            BacklashStatus::NotObservable { detail, .. } => {
                println!(
                    "  joint {}: not observable with this set-up — {detail}",
                    j.joint
                );
            }
            BacklashStatus::Negative { detail } => {
                println!("  joint {}: finding, not a value — {detail}", j.joint);
            }
        }
    }
    if let Some(q) = &position {
        println!(
            "  the arm is at {:?} deg",
            q.iter()
                .map(|r| (r.to_degrees() * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
    }
    if let Some(p) = &args.plot {
        hysteresis_plot(p, &run, &rig.name)?;
        println!("  wrote {}", p.display());
    }
    if let Some(p) = &args.json {
        let doc = json!({
            "rig": rig.name,
            "models": models_note,
            "plan": {
                "tests": plan.tests,
                "angles_deg": args.angles_deg,
                "overshoot_deg": args.overshoot_deg,
                "moves": moves,
                "captures": captures,
                "expected_duration_s": seconds,
            },
            "joints": run.joints,
            "stops": run.stops,
            "misses": run.misses,
            "measured_pixel_sigma_px": run.measured_pixel_sigma_px,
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
