//! `hips calibrate`: Static HIPS on a rig — choose the preplanned poses (reporting how well they
//! cover both images), move to each, capture, detect, append the sample to the dataset as it
//! comes (flushed), fit both cameras (eq. 1), and write the models, a report and the Fig. 7/11
//! plots into the run folder.
//!
//! Run folder: `plan.json` (the poses, so `--resume` continues with the same list),
//! `samples.jsonl` (one record per pose, with the cameras' focus), `cameras.json` (V4L2: every
//! camera control as read back at open; `cameras-resumed-N.json` for a resume after N poses),
//! `left.cahvor`/`right.cahvor`, `report.json` (with a warning when the fitted baseline points
//! the wrong way), `report.txt`, `residuals-left.png`/`residuals-right.png`, and
//! `kinematics.urdf` (the nominal chain with the bundle fit's kinematic corrections, fitted with
//! both cameras to the same samples; loadable by ROS tools and by `hips move --models`). On an
//! SO-101 rig (driver feetech or kinematics so101) also `lerobot-calibration.json`: the fitted
//! joint zeros as LeRobot homing offsets (`app::lerobot`, install: `docs/feetech.md`).
//!
//! SIGINT/SIGTERM holds the arm within one bus poll (the move in progress is cut short; a
//! finished observation is recorded), says where the arm stopped and how to resume, and exits
//! non-zero; a second signal turns torque off and exits at once (see `app::signals`). Before the first motion of a real arm the planned motion is
//! shown and must be confirmed on stdin, unless `--yes`.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use hips::coverage::image_coverage;
use hips::dataset::{DatasetWriter, Phase, SampleRecord};
use hips::hardware::Arm;
use hips::hips_loop::Observation;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use serde_json::json;

use crate::app::fit_report::{image_size, write_fit_report, COVERAGE_GRID, SIDES};
use crate::app::hardware::{open_rig, OpenOptions, RigArmDriver, RigCameras, RigHardware};
use crate::app::kinematics_file::write_corrected_kinematics;
use crate::app::lerobot;
use crate::app::mock_rig::default_mock_rig;
use crate::app::plan::{plan_from_here, rig_plan_settings, Plan, PLAN_FILE};
use crate::app::recording;
use crate::app::rig_settings::KINEMATICS_FILE;
use crate::app::session::{recording_observer, RecordState};
use crate::app::signals;
use crate::rig::{self, LoadedRig};

/// The dataset file of a run folder.
pub const DATASET_FILE: &str = "samples.jsonl";

/// The cameras' settings as read back at open (controls, focus, mode, identity), V4L2 rigs.
pub const CAMERAS_FILE: &str = "cameras.json";

/// Calibrate the cameras of a rig (Static HIPS).
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Rig file (default: the built-in mock rig; on --resume, the rig of the run).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial port of the servo bus, overriding the rig's `arm.port` (e.g. the link of
    /// `hips mock-servo`).
    #[arg(long)]
    pub port: Option<PathBuf>,
    /// Run folder (default: runs/calibrate-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Go on with an interrupted run: in --out, or in the folder given here.
    #[arg(long, num_args = 0..=1, value_name = "DIR")]
    pub resume: Option<Option<PathBuf>>,
    /// Do not ask before moving a real arm.
    #[arg(long)]
    pub yes: bool,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Number of preplan poses (default: the rig's hips.preplan_poses).
    #[arg(long)]
    pub poses: Option<usize>,
    /// Halton candidates the poses are chosen from.
    #[arg(long, default_value_t = 20_000)]
    pub candidates: usize,
    /// Mock rigs: use the oracle (projected points + noise) instead of rendered images.
    #[arg(long)]
    pub oracle: bool,
    /// Also record the run as MCAP with ROS 2 messages (see docs/ros.md). With --resume, give
    /// a new file: a recording is not appended to.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Testing: behave as if Ctrl-C were pressed after this many new samples.
    #[arg(long, hide = true)]
    pub stop_after: Option<usize>,
}

fn default_out() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from(format!("runs/calibrate-{secs}"))
}

/// The rig of a run: `--rig`, else the plan's rig file, else the built-in mock rig.
pub fn rig_of_run(rig: Option<&Path>, plan: Option<&Plan>) -> Result<LoadedRig> {
    match (rig, plan.and_then(|p| p.rig_file.as_ref())) {
        (Some(p), _) => Ok(rig::load(p)?),
        (None, Some(f)) => rig::load(Path::new(f))
            .with_context(|| format!("the run's rig file {f} (give another with --rig)")),
        (None, None) => default_mock_rig(),
    }
}

/// The preplan observations already in a dataset, checked against the plan: record `i` must
/// be preplan pose `i`.
fn done_of(records: &[SampleRecord], plan: &Plan, path: &Path) -> Result<Vec<Observation>> {
    if records.len() > plan.poses_rad.len() {
        bail!(
            "{}: {} records but the plan has {} poses",
            path.display(),
            records.len(),
            plan.poses_rad.len()
        );
    }
    for (i, r) in records.iter().enumerate() {
        if r.index != i || r.phase != Phase::Preplan || r.goal_rad != plan.poses_rad[i] {
            bail!(
                "{}: record {} is not preplan pose {i} of {} (index {}, phase {:?})",
                path.display(),
                i + 1,
                PLAN_FILE,
                r.index,
                r.phase
            );
        }
    }
    Ok(records.iter().map(SampleRecord::observation).collect())
}

fn confirm_motion(hw: &RigHardware, plan: &Plan, start: usize, yes: bool) -> Result<()> {
    if !hw.is_real_arm() || yes {
        return Ok(());
    }
    let todo = &plan.poses_rad[start..];
    let n = todo.first().map_or(0, Vec::len);
    println!(
        "About to move the real arm through {} preplan poses ({} done):",
        todo.len(),
        start
    );
    for j in 0..n {
        let (lo, hi) = todo.iter().fold((f64::MAX, f64::MIN), |(lo, hi), q| {
            (lo.min(q[j]), hi.max(q[j]))
        });
        println!(
            "  joint {j}: {:.1}° … {:.1}°",
            lo.to_degrees(),
            hi.to_degrees()
        );
    }
    if let Some(q) = todo.first() {
        let deg: Vec<String> = q.iter().map(|x| format!("{:.1}", x.to_degrees())).collect();
        println!("  first pose: [{}]°", deg.join(", "));
    }
    print!("Clear the workspace. Move the arm? [y/N] ");
    std::io::stdout().flush().ok();
    let mut line = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut line)
        .context("reading the confirmation from stdin")?;
    if !matches!(line.trim().to_ascii_lowercase().as_str(), "y" | "yes") {
        bail!("not confirmed: nothing moved (pass --yes to skip this question)");
    }
    Ok(())
}

fn coverage_line(pixels: &[[Vector2<f64>; 2]], plan_models: &[(u32, u32); 2]) -> String {
    let mut parts = Vec::new();
    for k in 0..2 {
        let px: Vec<Vector2<f64>> = pixels.iter().map(|p| p[k]).collect();
        let c = image_coverage(&px, plan_models[k], COVERAGE_GRID);
        parts.push(format!(
            "{} {:.0} % of cells, hull {:.0} %",
            SIDES[k],
            100.0 * c.cell_fraction,
            100.0 * c.hull_area_fraction
        ));
    }
    parts.join("; ")
}

/// The Homing Offsets the rig's Feetech servos reported at connect (joint order), or `None`
/// for an arm without them (a simulated one: the rig's `homing_offset_counts` are used).
fn lerobot_servo_homing(hw: &RigHardware) -> Option<Vec<i32>> {
    match &hw.arm.inner().driver {
        RigArmDriver::Feetech(arm) => Some(
            arm.connect_report()
                .servos
                .iter()
                .map(|s| s.homing_offset)
                .collect(),
        ),
        _ => None,
    }
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let (dir, resume) = match (&args.resume, &args.out) {
        (Some(Some(d)), _) => (d.clone(), true),
        (Some(None), Some(d)) => (d.clone(), true),
        (Some(None), None) => bail!("--resume needs the run folder: --resume DIR or --out DIR"),
        (None, Some(d)) => (d.clone(), false),
        (None, None) => (default_out(), false),
    };
    let old_plan = if resume {
        Some(Plan::read(&dir)?)
    } else {
        None
    };
    let loaded = rig_of_run(args.rig.as_deref(), old_plan.as_ref())?;
    let rig = &loaded.rig;
    let mut hw = open_rig(
        &loaded,
        &OpenOptions {
            force_oracle: args.oracle,
            port: args.port.clone(),
        },
    )?;
    let sizes = [
        image_size(&hw.nominal_models[0]),
        image_size(&hw.nominal_models[1]),
    ];
    let dataset = dir.join(DATASET_FILE);

    let (plan, writer, done) = if let Some(plan) = old_plan {
        if plan.rig_name != rig.name {
            bail!(
                "the run in {} was made for rig '{}', not '{}'",
                dir.display(),
                plan.rig_name,
                rig.name
            );
        }
        if plan
            .poses_rad
            .iter()
            .any(|q| q.len() != hw.kinematics.chain.dof())
        {
            bail!(
                "the plan's poses do not have the rig's {} joints",
                hw.kinematics.chain.dof()
            );
        }
        let (writer, records) = if dataset.exists() {
            DatasetWriter::append(&dataset)?
        } else {
            (DatasetWriter::create(&dataset)?, Vec::new())
        };
        let done = done_of(&records, &plan, &dataset)?;
        let focus = hips::dataset::single_focus(&records, &dataset)?;
        (plan, writer, (done, (!records.is_empty()).then_some(focus)))
    } else {
        if dataset.exists() {
            bail!(
                "{} already holds a dataset: continue it with --resume, or choose another --out",
                dir.display()
            );
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let settings = rig_plan_settings(
            rig,
            &hw.kinematics,
            matches!(hw.cameras, RigCameras::Mock(_) | RigCameras::Oracle(_)),
            args.poses.unwrap_or(rig.hips.preplan_poses),
            args.candidates,
        );
        // Poses the arm reaches from where it stands (its configuration family).
        let chosen = plan_from_here(&mut hw, &settings)?;
        let plan = Plan {
            rig_name: rig.name.clone(),
            rig_file: loaded
                .path
                .as_ref()
                .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
                .map(|p| p.display().to_string()),
            settings,
            poses_rad: chosen.iter().map(|c| c.0.clone()).collect(),
            predicted_px: chosen
                .iter()
                .map(|c| [[c.1[0].x, c.1[0].y], [c.1[1].x, c.1[1].y]])
                .collect(),
        };
        plan.write(&dir)?;
        (plan, DatasetWriter::create(&dataset)?, (Vec::new(), None))
    };
    let (done, done_focus) = done;
    let cameras_file = dir.join(CAMERAS_FILE);
    if let Some(record) = hw.camera_record() {
        let name = if resume {
            dir.join(format!("cameras-resumed-{}.json", done.len()))
        } else {
            cameras_file.clone()
        };
        std::fs::write(&name, serde_json::to_string_pretty(&record)? + "\n")
            .with_context(|| format!("writing {}", name.display()))?;
    }
    let predicted: Vec<[Vector2<f64>; 2]> = plan
        .predicted_px
        .iter()
        .map(|p| {
            [
                Vector2::new(p[0][0], p[0][1]),
                Vector2::new(p[1][0], p[1][1]),
            ]
        })
        .collect();
    println!(
        "hips calibrate on '{}' ({}): {} preplan poses, planned image coverage: {}",
        rig.name,
        hw.description,
        plan.poses_rad.len(),
        coverage_line(&predicted, &sizes)
    );
    let start = done.len();
    if start > 0 {
        println!("  resuming after {start} recorded poses");
    }
    confirm_motion(&hw, &plan, start, args.yes)?;

    // SIGINT/SIGTERM: `open_rig` gave the arm the process's stop token (app::signals); the
    // move in progress holds, and the observer stops the loop after recording.
    let state = RecordState::default();
    state.preplan_recorded.store(start, Ordering::SeqCst);
    let progress = ProgressBar::new(plan.poses_rad.len() as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} poses {eta}") {
        progress.set_style(style.progress_chars("=> "));
    }
    progress.set_message("preplan");
    progress.set_position(start as u64);

    // SO-101 rigs: the homing offsets the servos hold, for lerobot-calibration.json.
    let lerobot_rig = lerobot::is_lerobot_rig(rig);
    let servo_homing = lerobot_rig.then(|| lerobot_servo_homing(&hw)).flatten();
    let nominal_chain = hw.kinematics.chain.clone();
    let (hw, recorder) = recording::attach_if(hw, args.record.as_deref())?;
    let (mut hips_loop, _truth) = hw.into_loop();
    if let Some(focus) = done_focus {
        hips_loop.set_sample_focus(focus);
    }
    hips_loop.set_observer(recording_observer(
        writer,
        progress.clone(),
        state.clone(),
        args.stop_after,
    ));
    let run = hips_loop.resume_preplan(&plan.poses_rad, done);
    hips_loop.clear_observer();
    progress.finish_and_clear();
    if let Err(e) = run {
        if !signals::interrupted() {
            if let Err(stop) = hips_loop.arm.stop() {
                eprintln!("warning: stopping the arm failed: {stop}");
            }
        }
        let n = state.preplan_recorded.load(Ordering::SeqCst);
        let how = format!(
            "{n} of {} poses are recorded in {}; go on with `hips calibrate --resume {}`",
            plan.poses_rad.len(),
            dataset.display(),
            dir.display()
        );
        if signals::interrupted() {
            return Err(signals::stopped(&mut hips_loop.arm, &how));
        }
        if state.interrupted.load(Ordering::SeqCst) {
            bail!("stopped after --stop-after: the arm is stopped. {how}");
        }
        return Err(anyhow::Error::new(e).context(format!("calibration stopped. {how}")));
    }
    let fits = hips_loop.static_fit().context("the Static fit")?;
    if let Some(r) = &recorder {
        r.camera_models(&[fits[0].model.clone(), fits[1].model.clone()]);
    }
    let samples = hips_loop.samples_of(hips_loop.preplan())?;
    let baseline = hips::camera::check_baseline(&fits[0].model, &fits[1].model);
    let warnings: Vec<String> = baseline.warning().into_iter().collect();
    // The bundle fit of the same samples: the corrected kinematics a later `hips move
    // --models DIR` uses (for both its Static and On-Line moves).
    let (mut bundle_doc, mut bundle_text) = match hips_loop.bundle_fit() {
        Ok(b) => {
            if let Some(r) = &recorder {
                r.set_chain(hips_bin::record::CORRECTED, &b.chain);
                r.camera_models(&b.models);
            }
            let (mut doc, mut text) = write_corrected_kinematics(&dir, b, "hips calibrate")?;
            if lerobot_rig {
                // The measured joint zeros as LeRobot homing offsets (app::lerobot).
                match lerobot::write_lerobot_calibration(
                    &dir,
                    rig,
                    &nominal_chain,
                    &b.chain,
                    &b.kinematic_names,
                    servo_homing.as_deref(),
                ) {
                    Ok((d, t)) => {
                        doc["lerobot"] = d;
                        text.push_str(&t);
                    }
                    Err(e) => {
                        doc["lerobot"] = json!({"error": format!("{e:#}")});
                        text.push_str(&format!("  LeRobot calibration: not written ({e:#})\n"));
                    }
                }
            }
            (doc, text)
        }
        Err(e) => (
            json!({"error": e.to_string()}),
            format!("  bundle fit: not done ({e}); no {KINEMATICS_FILE} written\n"),
        ),
    };
    if lerobot_rig && bundle_doc.get("lerobot").is_none() {
        bundle_doc["lerobot"] = json!({"error": "no bundle fit"});
        bundle_text.push_str("  LeRobot calibration: not written (no bundle fit)\n");
    }
    let extra = json!({
        "command": "calibrate",
        "rig": rig.name,
        "run_dir": dir.display().to_string(),
        "preplan_poses": plan.poses_rad.len(),
        "fit": rig.hips.fit,
        "baseline": baseline,
        "focus": hips_loop.sample_focus(),
        "warnings": warnings,
        "bundle": bundle_doc,
    });
    let (doc, mut text) =
        write_fit_report(&dir, "hips calibrate: Static HIPS", &fits, &samples, extra)?;
    text.push_str(&bundle_text);
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    for w in &warnings {
        println!("  warning: {w}");
    }
    println!("{text}  wrote {}", dir.display());
    recording::finish(recorder)
}
