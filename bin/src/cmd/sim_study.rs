//! `hips sim-study`: the paper's simulation study (`paper-study.md`) on simulated hardware —
//! flight standard, Static HIPS and On-Line HIPS (plus improvements) over the 60-target grid;
//! with `--rig RIG` the same study through a mock rig's own HIPS loop
//! ([`crate::app::rig_study`]), over the rig's demo targets.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args as ClapArgs, ValueEnum};
use hips::hips_loop::TagCentre;
use hips_study::{
    oracle_loop, run_study, Method, PreplanFamily, PreplanSelection, RunOptions, StudyReport,
    StudySetup, Variant,
};

use crate::app::demo_targets::TargetChoice;
use crate::app::mock_rig::rig_or_default;
use crate::app::rig_study::{run_rig_study, RigStudyOptions};
use crate::rig::LoadedRig;
use crate::study::{plot, report};
use hips_study::realistic;

/// Targets of a rig study when `--targets` is not given.
const RIG_TARGETS: usize = 10;

/// Which version of the study to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VariantArg {
    /// The paper's: exact cameras, link-length errors, projected points + 0.5 px noise.
    Paper,
    /// Cameras drifted 1° about their vertical axis and 5 mm sideways; nominal models kept.
    Drift,
    /// Drift + 0.25° backlash + 4096-count encoders + rendered images + the AprilTag tracker.
    Realistic,
    /// Paper + truth-arm errors no method models: tilted pitch axes (0.3°), a 3 mm lateral
    /// elbow offset, a 0.05° periodic gear error, gravity sag (`docs/estimation.md`).
    Unmodelled,
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Self {
        match v {
            VariantArg::Paper => Variant::Paper,
            VariantArg::Drift => Variant::Drift,
            VariantArg::Realistic => Variant::Realistic,
            VariantArg::Unmodelled => Variant::Unmodelled,
        }
    }
}

/// Where the preplan poses are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PreplanArg {
    /// Elbow up, tool pitch 0–90° below horizontal: the configurations the IK uses.
    Working,
    /// Every joint over ±π.
    Full,
}

/// How the preplan's poses are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SelectArg {
    /// For the least predicted placement error over the protocol's work volume.
    Designed,
    /// Farthest apart in both images and the joints.
    Spread,
}

/// Run the paper's simulation study and print a table like its Table 2.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// First seed (noise draws, arm noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of seeds: seed, seed+1, … (the table per seed, then the mean over seeds).
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Study variant.
    #[arg(long, value_enum, default_value_t = VariantArg::Paper)]
    pub variant: VariantArg,
    /// Write the results as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write PNG plots (error per target, Fig. 5; newest-sample residual, Fig. 9) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Only the paper's three methods (no improvements).
    #[arg(long)]
    pub paper_only: bool,
    /// Where the preplan poses are drawn from: the arm's working branch (elbow up, tool pitch
    /// 0–90°; the default) or the whole joint space (every joint over ±π).
    #[arg(long, value_enum, default_value_t = PreplanArg::Working)]
    pub preplan: PreplanArg,
    /// How the preplan's poses are chosen from the visible candidates: `designed` (the default)
    /// for the least predicted placement error over the protocol's work volume
    /// (`hips::preplan_design`), `spread` farthest apart in both images and the joints.
    #[arg(long, value_enum, default_value_t = SelectArg::Designed)]
    pub preplan_select: SelectArg,
    /// Tool-pitch window of the working-branch preplan (degrees below horizontal, MIN,MAX).
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [0.0, 90.0])]
    pub preplan_pitch_deg: Vec<f64>,
    /// The camera parameters every fit estimates, as a rig's `[hips] fit`: all (the
    /// protocol), extrinsics (pose only) or linear (pose and the linear intrinsics).
    #[arg(long, default_value = "all")]
    pub fit: String,
    /// The kinematic corrections the bundle may estimate, as a rig's `[hips] corrections`:
    /// lengths+offsets (the default), all, none, or parameter names (comma separated, e.g.
    /// elbow.origin.x,wrist.origin.x,tip.origin.x).
    #[arg(long, default_value = "lengths+offsets")]
    pub corrections: String,
    /// Keep only preplan poses whose tool point lies in the protocol's work volume (the
    /// target grid's box and the approach height above it; no target is looked at).
    #[arg(long)]
    pub preplan_in_target_volume: bool,
    /// Also run On-Line HIPS with these transition weights (comma separated: `linear:S`,
    /// `const:W`, `exp:G`, `last:K:W`; preplan W = 1), each as `online_<weights>`.
    #[arg(long, value_delimiter = ',')]
    pub online_weights: Vec<String>,
    /// Fiducial noise σ of the oracle (px; the protocol's is 0.5; paper and drift variants).
    /// 0 shows the methods' bias.
    #[arg(long, default_value_t = 0.5)]
    pub sigma_px: f64,
    /// Only these grid indices (0–59, comma separated), e.g. for a quick look. With `--rig`:
    /// how many targets (one number, default 10), spread over the rig's usable demo targets as
    /// `hips demo --targets N` chooses them.
    #[arg(long, value_delimiter = ',')]
    pub targets: Option<Vec<usize>>,
    /// Run the study on this mock rig (arm and cameras `mock`) through its own HIPS loop, as
    /// `hips demo` does, instead of on the paper arm: each seed replaces the rig's `[mock]
    /// seed`; methods standard, static, static_paper, online, online_paper; `variant` is
    /// `rig:<rig name>`.
    #[arg(long, conflicts_with_all = [
        "variant", "plot", "paper_only", "preplan", "preplan_select", "preplan_pitch_deg", "online_weights",
        "sigma_px", "backlash_takeup_deg", "tag_centre",
    ])]
    pub rig: Option<PathBuf>,
    /// With `--rig`: the oracle (truth projection + `[hips] pixel_sigma_px` noise) instead of
    /// rendered images and the tag detector, whatever the rig says.
    #[arg(long, requires = "rig")]
    pub oracle: bool,
    /// With `--rig`: Halton candidates of the preplan.
    #[arg(long, default_value_t = 20_000, requires = "rig")]
    pub candidates: usize,
    /// Backlash take-up of every move (degrees, 0 = off, the protocol): each joint arrives
    /// from below after at least this much travel, so its gears rest on the same side at every
    /// stop. Matters only where there is backlash (the realistic variant's 0.25°).
    #[arg(long, default_value_t = 0.0)]
    pub backlash_takeup_deg: f64,
    /// Realistic variant: where a tag's pixel comes from: its corners through the nominal
    /// models' distortion (`model`, what the HIPS loop does on a rig) or the AprilTag
    /// library's centre (`detector`).
    #[arg(long, value_enum, default_value_t = TagCentreArg::Model)]
    pub tag_centre: TagCentreArg,
}

/// `--tag-centre`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TagCentreArg {
    /// From the four corners, corrected for the nominal models' distortion.
    Model,
    /// The detector's centre (the diagonals' intersection in the distorted image).
    Detector,
}

impl From<TagCentreArg> for TagCentre {
    fn from(a: TagCentreArg) -> Self {
        match a {
            TagCentreArg::Model => TagCentre::UndistortedCorners,
            TagCentreArg::Detector => TagCentre::Detector,
        }
    }
}

fn run_seed(args: &Args, seed: u64) -> Result<StudyReport> {
    let variant: Variant = args.variant.into();
    let mut setup = StudySetup::new(variant, seed).context("building the study set-up")?;
    setup.preplan_family = match (args.preplan, args.preplan_pitch_deg.as_slice()) {
        (PreplanArg::Full, _) => PreplanFamily::FullJointSpace,
        (PreplanArg::Working, [lo, hi]) if lo <= hi => PreplanFamily::WorkingBranch {
            pitch_min_rad: lo.to_radians(),
            pitch_max_rad: hi.to_radians(),
        },
        (PreplanArg::Working, w) => anyhow::bail!("--preplan-pitch-deg {w:?}: give MIN,MAX"),
    };
    setup.preplan_selection = match args.preplan_select {
        SelectArg::Designed => PreplanSelection::Designed,
        SelectArg::Spread => PreplanSelection::Spread,
    };
    setup.camera_fit = crate::app::rig_settings::fit_set(&args.fit).context("--fit")?;
    setup.corrections = args.corrections.parse().context("--corrections")?;
    if args.preplan_in_target_volume {
        setup.preplan_volume_m = Some(setup.target_volume_m());
    }
    if !(args.sigma_px.is_finite() && args.sigma_px >= 0.0) {
        anyhow::bail!("--sigma-px {}: give a noise σ ≥ 0 in pixels", args.sigma_px);
    }
    if variant == Variant::Realistic && args.sigma_px != 0.5 {
        anyhow::bail!(
            "--sigma-px is the oracle's noise; the realistic variant detects the tag in \
             rendered images"
        );
    }
    setup.sigma_px = args.sigma_px;
    if !(args.backlash_takeup_deg.is_finite() && (0.0..=10.0).contains(&args.backlash_takeup_deg)) {
        anyhow::bail!(
            "--backlash-takeup-deg {}: give 0 (off) … 10 degrees",
            args.backlash_takeup_deg
        );
    }
    setup.backlash_takeup_rad = args.backlash_takeup_deg.to_radians();
    let mut methods = if args.paper_only {
        Method::paper_methods()
    } else {
        Method::all_methods()
    };
    for text in &args.online_weights {
        let transition = text
            .parse()
            .with_context(|| format!("--online-weights {text}"))?;
        let m = Method::OnlineWeighted { transition };
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    let options = RunOptions {
        methods,
        grid_subset: args.targets.clone(),
        ..RunOptions::default()
    };
    let report = match variant {
        Variant::Paper | Variant::Drift | Variant::Unmodelled => {
            let mut l = oracle_loop(&setup, seed)?;
            run_study(&setup, seed, &mut l, &options)?
        }
        Variant::Realistic => {
            let (mut l, log) = realistic::realistic_loop(&setup, seed, args.tag_centre.into())?;
            let r = run_study(&setup, seed, &mut l, &options)?;
            let log = log.lock().map(|g| g.clone()).unwrap_or_default();
            eprintln!(
                "realistic: {} stereo captures, tag missed in {}",
                log.captures, log.misses
            );
            for (k, name) in ["left", "right"].iter().enumerate() {
                if let Some(e) = realistic::DetectionErrorStats::of(&log.centre_errors_px[k]) {
                    eprintln!(
                        "realistic: {name} tag centre − truth projection over {} detections: \
                         mean ({:+.3}, {:+.3}) px, σ ({:.3}, {:.3}) px, max {:.3} px",
                        e.count, e.mean_px.x, e.mean_px.y, e.sigma_px.x, e.sigma_px.y, e.max_px
                    );
                }
            }
            r
        }
    };
    Ok(report)
}

/// The rig and the options of `--rig`.
fn rig_study_of(args: &Args, path: &std::path::Path) -> Result<(LoadedRig, RigStudyOptions)> {
    let targets = match args.targets.as_deref() {
        None => TargetChoice::Count(RIG_TARGETS),
        Some([n]) => TargetChoice::Count(*n),
        Some(v) => anyhow::bail!(
            "--targets {v:?}: with --rig, give how many targets (one number, e.g. --targets 10)"
        ),
    };
    let loaded = rig_or_default(Some(path))?;
    Ok((
        loaded,
        RigStudyOptions {
            targets,
            oracle: args.oracle,
            candidates: args.candidates,
        },
    ))
}

/// Run the command.
pub fn run(args: Args) -> Result<()> {
    let mut reports = Vec::new();
    if args.backlash_takeup_deg > 0.0 {
        println!(
            "every move takes up backlash: each joint arrives from below after ≥ {}°",
            args.backlash_takeup_deg
        );
    }
    let rig = match &args.rig {
        Some(path) => Some(rig_study_of(&args, path)?),
        None => None,
    };
    let mut elapsed_s = Vec::new();
    for k in 0..args.seeds.max(1) {
        let seed = args.seed + k;
        let started = std::time::Instant::now();
        let r = match &rig {
            Some((loaded, options)) => run_rig_study(loaded, seed, options),
            None => run_seed(&args, seed),
        }
        .with_context(|| format!("seed {seed}"))?;
        elapsed_s.push(started.elapsed().as_secs_f64());
        print!("{}", report::table(&r));
        println!("seed {seed}: {:.2} s wall", started.elapsed().as_secs_f64());
        println!();
        reports.push(r);
    }
    if reports.len() > 1 {
        print!("{}", report::summary_table(&reports));
    }
    if let Some(path) = &args.json {
        let mut doc = report::document(&reports);
        if let Some(o) = doc.as_object_mut() {
            let takeup_deg = match &rig {
                // The rig's loop takes up backlash as its file says.
                Some((loaded, options)) => {
                    o.insert("rig_file".into(), serde_json::json!(args.rig));
                    o.insert(
                        "sensor".into(),
                        serde_json::json!(if options.oracle || loaded.rig.mock.oracle {
                            "oracle"
                        } else {
                            "rendered+apriltag"
                        }),
                    );
                    o.insert("candidates".into(), serde_json::json!(options.candidates));
                    loaded.rig.hips.backlash_takeup_deg
                }
                None => args.backlash_takeup_deg,
            };
            o.insert("backlash_takeup_deg".into(), serde_json::json!(takeup_deg));
            // Wall time of each seed (s): the speed target of a paper-variant seed.
            match o.get_mut("runs").and_then(|r| r.as_array_mut()) {
                Some(runs) => {
                    for (run, t) in runs.iter_mut().zip(&elapsed_s) {
                        if let Some(run) = run.as_object_mut() {
                            run.insert("elapsed_s".into(), serde_json::json!(t));
                        }
                    }
                }
                None => {
                    o.insert("elapsed_s".into(), serde_json::json!(elapsed_s.first()));
                }
            }
        }
        let text = serde_json::to_string_pretty(&doc)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for r in &reports {
            let series: Vec<(String, Vec<f64>)> = r
                .methods
                .iter()
                .map(|m| (m.name.clone(), m.errors_mm.clone()))
                .collect();
            let path = dir.join(format!("errors-{}-seed{}.png", r.variant, r.seed));
            plot::errors_per_target(
                &path,
                &format!("terminal error per target ({}, seed {})", r.variant, r.seed),
                &series,
            )?;
            if let Some(t) = &r.trace {
                let path = dir.join(format!("residuals-{}-seed{}.png", r.variant, r.seed));
                plot::newest_residuals(
                    &path,
                    &format!(
                        "{}: newest-sample residual, target {} ({}, seed {})",
                        t.method, t.grid_index, r.variant, r.seed
                    ),
                    &[
                        ("left".to_string(), t.left_px.clone()),
                        ("right".to_string(), t.right_px.clone()),
                    ],
                )?;
            }
        }
    }
    Ok(())
}
