//! `hips move`: put the tool on a target — pixels in both images, a target-board offset in
//! the frame of ≥ 3 board tags (or cue pixels), or a natural feature picked in the left image —
//! with the Static models (`--static`) or On-Line HIPS (the default). Prints the planned and
//! achieved motion, the final target estimate and the predicted precision.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::dataset::{read_dataset, Phase};
use hips::hips_loop::Observation;
use hips::planner::Kinematics;
use hips::target::Target;
use hips::target_move::{execute_target_move_with, plan_target_move, MoveMode, MoveReport};
use hips_bin::record::{self, CORRECTED};
use serde_json::json;
use vision::apriltag::AprilTagConfig;

use crate::app::hardware::{open_rig, OpenOptions};
use crate::app::mock_rig::rig_or_default;
use crate::app::motion::{
    board_cues, capture_pair, confirm_motion, describe, load_models, natural_feature,
    parse_offset_mm, parse_pixel, parse_stereo_pixel,
};
use crate::app::recording;
use crate::app::rig_settings::{calibrated_kinematics, estimator, KINEMATICS_FILE};
use crate::rig::LoadedRig;

/// Move the tool onto a target seen by the cameras.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Rig file (default: the built-in mock rig, rigs/mock.toml).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial port of the servo bus, overriding the rig's `arm.port` (e.g. the link of
    /// `hips mock-servo`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Folder of the calibration (`hips calibrate --out`): left/right models, the corrected
    /// kinematics `kinematics.urdf` (used when present) and, for On-Line moves, the dataset
    /// `samples.jsonl`.
    #[arg(long)]
    pub models: PathBuf,
    /// One IK move with the Static models instead of the On-Line approach.
    #[arg(long = "static")]
    pub static_only: bool,
    /// On-Line estimator: bundle (cameras + kinematic corrections) or camera (the paper's
    /// eq. 2); default: the rig's hips.estimator.
    #[arg(long)]
    pub estimator: Option<String>,
    /// Target pixels `lx,ly,rx,ry` (px).
    #[arg(long, allow_negative_numbers = true)]
    pub pixel: Option<String>,
    /// Target board: ids of ≥ 3 AprilTags on it, found in both images (first the origin, then
    /// the board's x direction), comma separated.
    #[arg(long, value_delimiter = ',')]
    pub board_tags: Option<Vec<u32>>,
    /// Target board: a cue's pixels `lx,ly,rx,ry`; give ≥ 3 (repeat the option).
    #[arg(long, allow_negative_numbers = true)]
    pub board_cue: Vec<String>,
    /// Offset of the target from the board's first cue along (x, y, normal) (mm), `ax,ay,az`.
    #[arg(long, allow_negative_numbers = true)]
    pub offset_mm: Option<String>,
    /// A natural feature at this left-image pixel `x,y`, matched in the right image.
    #[arg(long, allow_negative_numbers = true)]
    pub feature: Option<String>,
    /// σ of the target's own pixels (px) for the predicted precision (default: the rig's
    /// `hips.pixel_sigma_px`).
    #[arg(long)]
    pub target_sigma_px: Option<f64>,
    /// Do not ask before moving a real arm.
    #[arg(long)]
    pub yes: bool,
    /// Write the report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also record the move as MCAP with ROS 2 messages (see docs/ros.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

fn observations_of(dir: &std::path::Path) -> Result<Option<Vec<Observation>>> {
    let path = dir.join("samples.jsonl");
    if !path.exists() {
        return Ok(None);
    }
    let records = read_dataset(&path)?;
    hips::dataset::single_focus(&records, &path)?;
    let v: Vec<Observation> = records
        .into_iter()
        .filter(|r| r.phase == Phase::Preplan)
        .map(|r| r.observation())
        .collect();
    Ok(Some(v))
}

fn deg(v: &[f64]) -> Vec<f64> {
    v.iter()
        .map(|r| (r.to_degrees() * 1000.0).round() / 1000.0)
        .collect()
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
    let sigma = args
        .target_sigma_px
        .unwrap_or(loaded.rig.hips.pixel_sigma_px);
    let models = load_models(&args.models)?;
    let (hw, recorder) = recording::attach_if(hw, args.record.as_deref())?;
    let (hips, truth) = hw.into_loop();
    let mut hips = hips.with_nominal_models(models.clone());
    if let Some(r) = &recorder {
        r.camera_models(&models);
    }
    if let Some(name) = &args.estimator {
        hips.settings.estimator = estimator(name).context("--estimator")?;
    }
    if let Some(k) = calibrated_kinematics(&hips.kinematics, &args.models)? {
        println!(
            "  kinematics: {} (corrected by the calibration)",
            args.models.join(KINEMATICS_FILE).display()
        );
        if let (Some(r), Some(c)) = (&recorder, k.chain()) {
            r.set_chain(CORRECTED, c);
        }
        hips = hips.with_corrected_kinematics(k);
    }
    let mode = if args.static_only {
        MoveMode::Static
    } else {
        MoveMode::OnLine
    };
    // The calibration samples: the Static fit's covariance (precision) and the On-Line start.
    match observations_of(&args.models)? {
        Some(obs) if !obs.is_empty() => {
            let poses: Vec<Vec<f64>> = obs.iter().map(|o| o.joints.clone()).collect();
            hips.resume_preplan(&poses, obs)
                .context("loading the calibration samples")?;
            hips.static_fit()
                .context("refitting the calibration samples")?;
        }
        _ if mode == MoveMode::OnLine => bail!(
            "{}: no samples.jsonl with preplan samples; an On-Line move needs the calibration \
             samples (run hips calibrate --out DIR, or move with --static)",
            args.models.display()
        ),
        _ => {}
    }

    let given = [
        args.pixel.is_some(),
        args.board_tags.is_some() || !args.board_cue.is_empty(),
        args.feature.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        bail!("give exactly one target: --pixel, --board-tags/--board-cue with --offset-mm, or --feature");
    }
    let current = hips.models().cloned().context("no camera models loaded")?;
    let mut feature_score = None;
    let target = if let Some(p) = &args.pixel {
        Target::Image(parse_stereo_pixel(p)?)
    } else if let Some(f) = &args.feature {
        let images = capture_pair(&mut hips.cameras)?;
        let (px, score) = natural_feature([&images[0], &images[1]], &current, parse_pixel(f)?)?;
        feature_score = Some(score);
        Target::Image(px)
    } else {
        let offsets_m = parse_offset_mm(
            args.offset_mm
                .as_deref()
                .context("a board target needs --offset-mm ax,ay,az")?,
        )?;
        let cues = if let Some(ids) = &args.board_tags {
            let images = capture_pair(&mut hips.cameras)?;
            let family = AprilTagConfig::default();
            board_cues([&images[0], &images[1]], ids, family)?
        } else {
            args.board_cue
                .iter()
                .map(|c| parse_stereo_pixel(c))
                .collect::<Result<Vec<_>>>()?
        };
        Target::Frame { cues, offsets_m }
    };

    let plan = plan_target_move(&mut hips, &target, mode).context("planning the move")?;
    let p = plan.target.point;
    println!(
        "hips move on '{}' ({description}), {} ({mode:?})",
        loaded.rig.name,
        describe(&target)
    );
    if let Some(s) = feature_score {
        println!("  feature matched in the right image, NCC {s:.3}");
    }
    println!(
        "  planned: target ({:.4}, {:.4}, {:.4}) m; joints {:?} → {:?} deg (largest change \
         {:.2}°, {} moves{})",
        p.x,
        p.y,
        p.z,
        deg(&plan.start_joints_rad),
        deg(&plan.goal_joints_rad),
        plan.max_joint_change_rad.to_degrees(),
        plan.moves,
        if plan.steps > 0 {
            format!(", then {} approach steps", plan.steps)
        } else {
            String::new()
        }
    );
    if real {
        confirm_motion(
            &format!(
                "to joints {:?} deg (largest change {:.1}°)",
                deg(&plan.goal_joints_rad),
                plan.max_joint_change_rad.to_degrees()
            ),
            args.yes,
        )?;
    }
    if let Some(r) = &recorder {
        hips.set_observer(r.observer(Box::new(|_| Ok(()))));
    }
    let approach = |h: &mut _, t: &_| record::estimator::approach(h, t, recorder.as_ref());
    let report = match execute_target_move_with(&mut hips, &target, plan, sigma, approach) {
        Ok(r) => r,
        Err(_) if crate::app::signals::interrupted() => {
            drop(recorder);
            return Err(crate::app::signals::stopped(
                &mut hips.arm,
                "The move was cut short.",
            ));
        }
        Err(e) => return Err(anyhow::Error::new(e).context("moving")),
    };
    if let Some(r) = &recorder {
        // The models and kinematics of each refit are on the recording already.
        r.approach(&report.step_log);
    }
    print_report(&report);
    let truth_tool_m = truth.as_ref().and_then(|t| t.tool_position().ok());
    if let Some(t) = truth_tool_m {
        println!(
            "  simulator truth: tool at ({:.4}, {:.4}, {:.4}) m",
            t.x, t.y, t.z
        );
    }
    if let Some(path) = &args.json {
        let doc = json!({
            "rig": loaded.rig.name,
            "mode": mode,
            "target": target,
            "report": report,
            "predicted_precision_mm": report.predicted.map(|p| p.precision_rss_mm),
            "truth_tool_m": truth_tool_m.map(|t| [t.x, t.y, t.z]),
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    recording::finish(recorder)
}

fn print_report(r: &MoveReport) {
    let t = r.target.point;
    println!(
        "  achieved: joints {:?} deg (change {:?} deg), {} moves, {} approach steps{}, samples \
         {} / {}",
        deg(&r.final_joints_rad),
        deg(&r.joint_change_rad),
        r.moves,
        r.steps,
        if r.stopped_early {
            " (stopped early)"
        } else {
            ""
        },
        r.samples[0],
        r.samples[1]
    );
    println!(
        "  final target estimate ({:.4}, {:.4}, {:.4}) m, moved {:.2} mm by the refits; tool \
         (nominal kinematics) {:.2} mm from it",
        t.x,
        t.y,
        t.z,
        r.target_change_m * 1e3,
        (r.tool_m - t).norm() * 1e3
    );
    match &r.predicted {
        Some(p) => println!(
            "  predicted precision: {:.2} mm RSS 1σ ({:.2} mm 3σ along the worst axis)",
            p.precision_rss_mm, p.largest_axis_3sigma_mm
        ),
        None => println!("  predicted precision: unknown (no calibration samples)"),
    }
}
