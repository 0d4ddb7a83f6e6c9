//! `clem sim`: headless scripted runs of the puncture procedure and replays of their logs.

use anyhow::{Context, Result, bail};
use clap::Args;
use clem_anatomy::{Scene, builtin_scene, default_cache_root, read_scene};
use clem_sim::script::MAX_DURATION_S;
use clem_sim::{HeadlessOptions, RunResult, Script, SessionConfig, read_log, replay, run_headless};
use std::path::{Path, PathBuf};

/// Arguments of `clem sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The scene folder (scene.toml and meshes); without it, the built-in phantom.
    #[arg(long, conflicts_with = "ct")]
    pub scene: Option<PathBuf>,
    /// A CT to build the trainer's scene from (DICOM folder or NIfTI file).
    #[arg(long, conflicts_with_all = ["headless", "replay"])]
    pub ct: Option<PathBuf>,
    /// The haptic device of the trainer: virtual (the mouse), udp:ADDR, openhaptics.
    #[arg(long, default_value = "virtual")]
    pub device: String,
    /// The trainer's stereo mode: mono (when left out), anaglyph, side-by-side, top-bottom.
    #[arg(long)]
    pub stereo: Option<String>,
    /// The trainer's skin opacity to start with, 0..1 (1 when left out).
    #[arg(long)]
    pub skin_opacity: Option<f32>,
    /// Run without a window, driving a virtual device by --script.
    #[arg(long)]
    pub headless: bool,
    /// The procedure script (TOML, `[[step]]` tables) for --headless.
    #[arg(long, requires = "headless")]
    pub script: Option<PathBuf>,
    /// Allow a --headless run whose script plans more than this many seconds (3600 when left
    /// out).
    #[arg(long, requires = "headless", value_name = "S")]
    pub max_duration_s: Option<f64>,
    /// Write the session log (session.jsonl) and the result (result.json) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replay a session log and print its metrics (recomputed from the recorded tool states).
    #[arg(long, conflicts_with_all = ["headless", "script"])]
    pub replay: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl SimArgs {
    /// `clem` without a command: the trainer on the built-in phantom with the mouse.
    pub fn trainer_defaults() -> Self {
        Self {
            scene: None,
            ct: None,
            device: "virtual".to_owned(),
            stereo: None,
            skin_opacity: None,
            headless: false,
            script: None,
            max_duration_s: None,
            out: None,
            replay: None,
            json: false,
        }
    }
}

/// The scene named by `--scene`, or the built-in phantom (cached).
pub fn load_scene(scene: Option<&Path>) -> Result<(Scene, String)> {
    match scene {
        Some(dir) => Ok((read_scene(dir)?, dir.display().to_string())),
        None => {
            let (scene, _) = builtin_scene(default_cache_root().as_deref())
                .context("cannot build the built-in phantom scene")?;
            Ok((scene, "builtin".to_owned()))
        }
    }
}

/// Runs `clem sim --headless` or `clem sim --replay`; the window is `clem-app`'s.
pub fn run(args: &SimArgs) -> Result<()> {
    if let Some(log) = &args.replay {
        refuse_window_options(args, "--replay", "the recorded tool states are replayed")?;
        if let Some(out) = &args.out {
            bail!(
                "--out {} has no effect with --replay (a replay writes nothing); leave it out",
                out.display()
            );
        }
        return run_replay(args, log);
    }
    if !args.headless {
        return run_window(args);
    }
    refuse_window_options(args, "--headless", "the script drives a virtual device")?;
    let max_duration_s = args.max_duration_s.unwrap_or(MAX_DURATION_S);
    if !(max_duration_s.is_finite() && max_duration_s > 0.0) {
        bail!("--max-duration-s {max_duration_s}: must be a positive number of seconds");
    }
    let Some(script_path) = &args.script else {
        bail!("clem sim --headless needs --script FILE.toml");
    };
    let text = std::fs::read_to_string(script_path)
        .with_context(|| format!("cannot read {}", script_path.display()))?;
    let script = Script::parse(&text).with_context(|| script_path.display().to_string())?;
    let (scene, label) = load_scene(args.scene.as_deref())?;
    // Checked before anything starts, so a bad script is one clear line.
    script
        .plan(&scene)
        .and_then(|plan| plan.check_duration(max_duration_s))
        .with_context(|| script_path.display().to_string())?;
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    }
    let options = HeadlessOptions {
        log: args.out.as_ref().map(|o| o.join("session.jsonl")),
        scene_label: label,
        max_duration_s,
        ..HeadlessOptions::default()
    };
    let result = run_headless(&scene, &script, SessionConfig::shipped()?, &options)?;
    let json = result_json(&result);
    if let Some(out) = &args.out {
        let path = out.join("result.json");
        std::fs::write(&path, format!("{json:#}\n"))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        println!("{json}");
    } else {
        print_human(&result);
    }
    Ok(())
}

/// `--device` as the trainer reads it.
fn parse_device(device: &str) -> Result<clem_app::DeviceChoice> {
    device
        .parse()
        .map_err(|e| anyhow::anyhow!("--device '{device}': {e}"))
}

/// Refuses the trainer window's options in a run without a window (`mode`: `--headless` or
/// `--replay`; `device_note`: why its device is not the user's).
fn refuse_window_options(args: &SimArgs, mode: &str, device_note: &str) -> Result<()> {
    if parse_device(&args.device)? != clem_app::DeviceChoice::Virtual {
        bail!(
            "--device {} has no effect with {mode} ({device_note}); leave it out",
            args.device
        );
    }
    if args.stereo.is_some() {
        bail!("--stereo has no effect with {mode} (no window); leave it out");
    }
    if args.skin_opacity.is_some() {
        bail!("--skin-opacity has no effect with {mode} (no window); leave it out");
    }
    Ok(())
}

/// Opens the trainer window.
pub fn run_window(args: &SimArgs) -> Result<()> {
    let device = parse_device(&args.device)?;
    let stereo_name = args.stereo.as_deref().unwrap_or("mono");
    let stereo = clem_render::StereoMode::parse(stereo_name).with_context(|| {
        format!("--stereo '{stereo_name}': expected mono, anaglyph, side-by-side or top-bottom")
    })?;
    let skin_opacity = args.skin_opacity.unwrap_or(1.0);
    if !(0.0..=1.0).contains(&skin_opacity) {
        bail!("--skin-opacity {skin_opacity}: must be within 0 to 1");
    }
    clem_app::run_trainer(clem_app::TrainerOptions {
        scene: args.scene.clone(),
        ct: args.ct.clone(),
        device,
        stereo,
        skin_opacity,
        ..clem_app::TrainerOptions::default()
    })
}

/// The JSON of a run: the metrics and the servo's figures.
fn result_json(r: &RunResult) -> serde_json::Value {
    let mut json = r.metrics.to_json();
    json["servo"] = serde_json::json!({
        "rate_hz": r.servo.rate_hz,
        "p50_period_error_us": r.servo.period_error_p50_us,
        "p99_period_error_us": r.servo.period_error_p99_us,
        "max_period_error_us": r.servo.period_error_max_us,
        "overruns": r.servo.overruns,
        "ticks": r.servo.ticks,
        "p99_compute_us": r.servo.compute_p99_us,
        "clamped_ticks": r.servo.clamped_ticks,
        "watchdog_trips": r.servo.watchdog_trips,
        "realtime_priority": r.realtime_priority,
    });
    json["frames"] = serde_json::json!(r.frames);
    json["deform_p50_us"] = serde_json::json!(r.deform_p50_us);
    json["dropped_records"] = serde_json::json!(r.dropped_records);
    json["log"] = serde_json::json!(r.log.as_ref().map(|p| p.display().to_string()));
    json
}

fn print_human(r: &RunResult) {
    let m = &r.metrics;
    println!("outcome: {}  (score {:.0})", m.outcome().name(), m.score());
    println!(
        "attempts {}, redirections {}, max depth {:.1} mm, complications: {}",
        m.attempts,
        m.redirections,
        m.max_depth_mm,
        match m.complications().as_slice() {
            [] => "none".to_owned(),
            c => c.join(", "),
        }
    );
    if let Some(t) = m.time_to_flashback_s() {
        println!("time to flashback {t:.2} s");
    }
    if let (Some(a), Some(n)) = (m.angle_to_skin_deg, m.angle_to_notch_deg) {
        println!("needle {a:.0}° to the skin, {n:.0}° from the direction to the sternal notch");
    }
    println!(
        "servo {:.1} Hz, period error p99 {:.1} µs, {} overruns, tick compute p99 {:.1} µs",
        r.servo.rate_hz, r.servo.period_error_p99_us, r.servo.overruns, r.servo.compute_p99_us
    );
    if let Some(log) = &r.log {
        println!("log: {}", log.display());
    }
}

fn run_replay(args: &SimArgs, path: &Path) -> Result<()> {
    let log = read_log(path)?;
    let scene_dir = match (&args.scene, log.header.scene.as_str()) {
        (Some(dir), _) => Some(dir.clone()),
        (None, "builtin") => None,
        (None, dir) => Some(PathBuf::from(dir)),
    };
    let (scene, _) = load_scene(scene_dir.as_deref())?;
    let metrics = replay(&scene, &log, SessionConfig::shipped()?)
        .with_context(|| path.display().to_string())?;
    let mut json = metrics.to_json();
    let recomputed = metrics.to_json();
    // The summary keys whose recomputed value differs from the recorded one (`None`: the log
    // has no summary).
    let differing: Option<Vec<&str>> = log.summary.as_ref().map(|s| {
        recomputed
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(k, v)| s.get(k.as_str()) != Some(v))
            .map(|(k, _)| k.as_str())
            .collect()
    });
    let matches = differing.as_ref().map(Vec::is_empty);
    json["ticks"] = serde_json::json!(log.ticks.len());
    json["truncated"] = serde_json::json!(log.truncated);
    json["gaps"] = serde_json::json!(log.gaps);
    json["matches_recorded"] = serde_json::json!(matches);
    if args.json {
        println!("{json}");
    } else {
        println!(
            "replayed {} ticks{}: outcome {} (score {:.0}), attempts {}, max depth {:.1} mm",
            log.ticks.len(),
            if log.truncated {
                " (log cut short: last line torn)"
            } else {
                ""
            },
            metrics.outcome().name(),
            metrics.score(),
            metrics.attempts,
            metrics.max_depth_mm
        );
        match matches {
            Some(true) => println!("identical to the recorded summary"),
            Some(false) => println!("DIFFERS from the recorded summary"),
            None => println!("the log has no summary (the run did not end normally)"),
        }
    }
    match differing {
        Some(keys) if !keys.is_empty() => bail!(
            "{}: the replay differs from the recorded summary in: {}",
            path.display(),
            keys.join(", ")
        ),
        _ => Ok(()),
    }
}
