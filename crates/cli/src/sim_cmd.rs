//! `clem sim`: headless scripted runs of the puncture procedure and replays of their logs.

use anyhow::{Context, Result, bail};
use clap::Args;
use clem_app::scene_cache::{builtin_scene, default_cache_root};
use clem_app::{MaterialChoice, choose_materials};
use clem_haptics::{DeviceModel, VirtualDeviceConfig};
use clem_io::read_scene;
use clem_scene::Scene;
use clem_sim::script::{MAX_DURATION_S, Script};
use clem_sim::{
    HeadlessOptions, RunResult, SessionConfig, read_log, replay, run_driven, run_headless,
};
use std::path::{Path, PathBuf};

/// Arguments of `clem sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The scene folder (scene.toml and meshes); without it, the built-in phantom.
    #[arg(long, conflicts_with = "ct")]
    pub scene: Option<PathBuf>,
    /// A generated patient's scene instead (`clem patient --seed SEED`, right side), built
    /// and cached on first use.
    #[arg(long, value_name = "SEED", conflicts_with_all = ["scene", "ct"])]
    pub patient: Option<u64>,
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
    #[arg(long, value_parser = crate::parse::finite_f32, allow_hyphen_values = true)]
    pub skin_opacity: Option<f32>,
    /// The trainer's detail: auto (light on a CPU rasteriser such as llvmpipe: no MSAA, the
    /// tissues under the skin decimated; full on a GPU), full or light.
    #[arg(long, value_parser = parse_quality)]
    pub quality: Option<clem_render::QualityChoice>,
    /// Run without a window: a virtual device driven by --script, or the --device given (a
    /// driver moves the tool) for --duration-s.
    #[arg(long)]
    pub headless: bool,
    /// How long a --headless run with a real --device lasts, s.
    #[arg(
        long,
        requires = "headless",
        conflicts_with = "script",
        value_name = "S",
        value_parser = crate::parse::finite,
        allow_hyphen_values = true
    )]
    pub duration_s: Option<f64>,
    /// The procedure script (TOML, `[[step]]` tables) for --headless.
    #[arg(long, requires = "headless")]
    pub script: Option<PathBuf>,
    /// Allow a --headless run whose script plans more than this many seconds (3600 when left
    /// out).
    #[arg(
        long,
        requires = "headless",
        value_name = "S",
        value_parser = crate::parse::finite,
        allow_hyphen_values = true
    )]
    pub max_duration_s: Option<f64>,
    /// Run the --script on a simulated clock (exact 1 ms servo ticks, the skin updated every
    /// 1/60 s of simulated time) as fast as the CPU allows: the same session and log, without
    /// the servo's timing figures.
    #[arg(long)]
    pub fast: bool,
    /// Write the session log (session.jsonl) and the result (result.json) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the force trace of a --headless run here (CSV, one row per servo tick:
    /// time_s,tool,depth_mm,force_n,rendered_force_n,tissue,event; see docs/trace.md).
    #[arg(long, requires = "headless", value_name = "FILE.csv")]
    pub trace: Option<PathBuf>,
    /// Draw the --trace as force against depth to this PNG (needs --trace: the picture is of
    /// the file written).
    #[arg(long, requires = "trace", value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Replay a session log and print its metrics (recomputed from the recorded tool states).
    #[arg(long, conflicts_with_all = ["headless", "script"])]
    pub replay: Option<PathBuf>,
    /// The skin's parameter sets (a file written by `clem fit --save`; each set needs
    /// `stiffness_n_per_mm`): the needle's and the finger's come from here, a set the file
    /// lacks from the shipped params/default.toml.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// The set of --params for the needle.
    #[arg(long, requires = "params", default_value = clem_app::NEEDLE_SET)]
    pub needle_set: String,
    /// The set of --params for the fingertip.
    #[arg(long, requires = "params", default_value = clem_app::FINGER_SET)]
    pub finger_set: String,
    /// The limits of the virtual device: touch (Geomagic Touch), falcon (Novint Falcon),
    /// inverse3 (Haply Inverse3), ideal (none: forces as the tissue makes them). A real
    /// --device reports its own.
    #[arg(long, value_name = "MODEL", default_value = "touch", value_parser = parse_device_model)]
    pub device_model: DeviceModel,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Record each procedure for this trainee in the records database (`clem records`): the
    /// --headless run's, or each one done in the window (whose trainee field starts with it;
    /// without it the window uses the trainee it remembers).
    #[arg(long, value_name = "NAME")]
    pub trainee: Option<String>,
    /// The records database: a SQLite file or a postgres:// URL (else CLEM_DB, else
    /// $XDG_DATA_HOME/clem/records.sqlite); --headless records only with --trainee.
    #[arg(long, value_name = "FILE|URL")]
    pub db: Option<String>,
}

/// `--device-model` by name.
fn parse_device_model(name: &str) -> Result<DeviceModel, String> {
    DeviceModel::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = DeviceModel::ALL.iter().map(|m| m.name()).collect();
        format!("expected one of {}", names.join(", "))
    })
}

/// The skin's sets (shipped, or --params's) and the session configuration they make, for the
/// virtual device of --device-model (a real device's own limits replace it when it runs).
fn session_config(args: &SimArgs) -> Result<(SessionConfig, MaterialChoice)> {
    let materials = choose_materials(args.params.as_deref(), &args.needle_set, &args.finger_set)?;
    let config = SessionConfig {
        device: VirtualDeviceConfig::for_model(args.device_model).capabilities,
        ..SessionConfig::with_skin(materials.mechanics.clone())
    };
    Ok((config, materials))
}

impl SimArgs {
    /// `clem` without a command: the trainer on the built-in phantom with the mouse.
    pub fn trainer_defaults() -> Self {
        Self {
            scene: None,
            patient: None,
            ct: None,
            device: "virtual".to_owned(),
            stereo: None,
            skin_opacity: None,
            quality: None,
            headless: false,
            duration_s: None,
            script: None,
            max_duration_s: None,
            fast: false,
            out: None,
            trace: None,
            plot: None,
            replay: None,
            params: None,
            needle_set: clem_app::NEEDLE_SET.to_owned(),
            finger_set: clem_app::FINGER_SET.to_owned(),
            device_model: DeviceModel::Touch,
            json: false,
            trainee: None,
            db: None,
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
    if args.fast && !(args.headless && args.script.is_some()) {
        bail!(
            "--fast runs a --headless --script on a simulated clock; a window or a --device a \
             driver moves runs in real time: leave --fast out"
        );
    }
    if args.replay.is_some() && (args.trainee.is_some() || args.db.is_some()) {
        bail!(
            "--trainee and --db record new procedures; --replay recomputes a recorded one: \
             leave them out"
        );
    }
    if args.headless && args.db.is_some() && args.trainee.is_none() {
        bail!("--db names where --trainee's procedures are recorded: give --trainee NAME too");
    }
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
        return run_window(args, None);
    }
    let max_duration_s = args.max_duration_s.unwrap_or(MAX_DURATION_S);
    if !(max_duration_s.is_finite() && max_duration_s > 0.0) {
        bail!("--max-duration-s {max_duration_s}: must be a positive number of seconds");
    }
    let device = parse_device(&args.device)?;
    if device != clem_app::DeviceChoice::Virtual || args.duration_s.is_some() {
        return run_driven_cli(args, &device, max_duration_s);
    }
    refuse_window_options(args, "--headless", "the script drives a virtual device")?;
    let Some(script_path) = &args.script else {
        bail!(
            "clem sim --headless needs --script FILE.toml (or --device udp:ADDR --duration-s S \
             for a run a driver moves)"
        );
    };
    let script_path =
        &crate::paths::input_file(script_path, "--script", "script file (TOML)", None)?;
    let text = std::fs::read_to_string(script_path)
        .with_context(|| format!("cannot read {}", script_path.display()))?;
    let script = Script::parse(&text).with_context(|| script_path.display().to_string())?;
    let (scene, label) =
        load_scene(crate::patient_cmd::scene_dir(args.scene.as_deref(), args.patient)?.as_deref())?;
    // Checked before anything starts, so a bad script is one clear line.
    let planned_s = script
        .plan(&scene)
        .and_then(|plan| {
            plan.check_duration(max_duration_s)
                .map(|()| plan.duration_s())
        })
        .with_context(|| script_path.display().to_string())?;
    let options = headless_options(args, label, max_duration_s)?;
    let (config, materials) = session_config(args)?;
    let result = if args.fast {
        clem_sim::run_simulated(&scene, &script, config, &options)?
    } else {
        crate::progress::while_running("clem sim", planned_s, || {
            run_headless(&scene, &script, config, &options)
        })?
    };
    report(args, &result, &materials, None)
}

/// `clem sim --headless --device D --duration-s S`: the servo on a real device (in the
/// trainer's frame mapping, its origin in front of the insertion site) for S seconds.
fn run_driven_cli(
    args: &SimArgs,
    device: &clem_app::DeviceChoice,
    max_duration_s: f64,
) -> Result<()> {
    refuse_display_options(args, "--headless")?;
    if args.script.is_some() {
        bail!(
            "--script drives the virtual device; with --device {} a driver moves the tool: \
             give --duration-s S instead of --script",
            args.device
        );
    }
    if *device == clem_app::DeviceChoice::Virtual {
        bail!(
            "--duration-s needs a --device that someone moves (udp:ADDR, openhaptics); the \
             virtual device is driven by --script"
        );
    }
    let Some(duration_s) = args.duration_s else {
        bail!(
            "--device {} with --headless needs --duration-s S (how long to run)",
            args.device
        );
    };
    if !(duration_s.is_finite() && duration_s > 0.0) {
        bail!("--duration-s {duration_s}: must be a positive number of seconds");
    }
    if duration_s > max_duration_s {
        bail!(
            "--duration-s {duration_s} is longer than {max_duration_s} s; raise --max-duration-s \
             to allow it"
        );
    }
    let (scene, label) =
        load_scene(crate::patient_cmd::scene_dir(args.scene.as_deref(), args.patient)?.as_deref())?;
    let skin_point = scene
        .landmark(clem_scene::landmark::INSERTION_SITE)
        .context("the scene has no insertion_site landmark to place the device in front of")?;
    let origin = skin_point - clem_app::REAL_DEVICE_STANDOFF_MM * glam::DVec3::Y;
    if args.device_model != DeviceModel::Touch {
        bail!(
            "--device-model {} sets the virtual device's limits; --device {} reports its own: \
             leave --device-model out",
            args.device_model.name(),
            args.device
        );
    }
    let options = headless_options(args, label, max_duration_s)?;
    let (config, materials) = session_config(args)?;
    let (result, counters) = match device {
        clem_app::DeviceChoice::Udp(addr) => {
            let udp = clem_haptics::udp::UdpDevice::bind(
                addr.as_str(),
                clem_haptics::udp::UdpConfig::default(),
            )
            .with_context(|| format!("cannot listen for the UDP haptic bridge on {addr}"))?;
            eprintln!(
                "listening for a driver on udp:{} for {duration_s} s",
                udp.local_addr()
            );
            let counters = udp.counters();
            let mapped = clem_app::SceneMappedDevice::front_view(udp, origin);
            (
                crate::progress::while_running("clem sim", duration_s, || {
                    run_driven(&scene, mapped, config, &options, duration_s)
                })?,
                Some(counters),
            )
        }
        other => {
            let opened = clem_app::open_device(other, args.device_model, origin, skin_point)?;
            (
                crate::progress::while_running("clem sim", duration_s, || {
                    run_driven(&scene, opened.device, config, &options, duration_s)
                })?,
                None,
            )
        }
    };
    report(
        args,
        &result,
        &materials,
        counters.map(|c| c.get().peers_rejected),
    )
}

/// The options of a headless run: the log in `--out` (created here), the scene's label, the
/// longest run allowed.
fn headless_options(args: &SimArgs, label: String, max_duration_s: f64) -> Result<HeadlessOptions> {
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    }
    if let Some(plot) = &args.plot {
        // A plot that cannot be written is refused before the run.
        crate::plot::png_folder(plot)?;
    }
    Ok(HeadlessOptions {
        device: VirtualDeviceConfig::for_model(args.device_model),
        log: args
            .out
            .as_ref()
            .map(|o| o.join("session.jsonl"))
            .or(crate::records_cmd::prepare_recording(args, &label)?),
        trace: args.trace.clone(),
        scene_label: label,
        max_duration_s,
        ..HeadlessOptions::default()
    })
}

/// Writes result.json (with --out) and prints the result as JSON or text.
fn report(
    args: &SimArgs,
    result: &RunResult,
    materials: &MaterialChoice,
    peers_rejected: Option<u64>,
) -> Result<()> {
    if let (Some(plot), Some(trace)) = (&args.plot, &result.trace) {
        crate::trace_plot::plot_trace(&trace.path, plot)?;
    }
    let mut json = result_json(result);
    // A simulated clock has no servo timing to report.
    json["clock"] = serde_json::json!(if args.fast { "simulated" } else { "realtime" });
    if args.fast
        && let Some(fields) = json.as_object_mut()
    {
        fields.remove("servo");
    }
    json["params"] = clem_app::params_json(args.params.as_deref(), materials);
    if let Some(n) = peers_rejected {
        json["safety"]["peers_rejected"] = serde_json::json!(n);
    }
    if let Some(out) = &args.out {
        let path = out.join("result.json");
        std::fs::write(&path, format!("{json:#}\n"))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    // --trainee: the procedure into the records database; a failure is reported after the
    // result is shown.
    let recorded = crate::records_cmd::record_run(args, result.log.as_deref(), &json);
    if let Ok(Some(record)) = &recorded {
        json["record"] = record.clone();
    }
    // Without --out the log was a temporary file: it lives on in the database only.
    let stored_only;
    let result = if args.trainee.is_some() && args.out.is_none() {
        json["log"] = serde_json::Value::Null;
        stored_only = RunResult {
            log: None,
            ..result.clone()
        };
        &stored_only
    } else {
        result
    };
    if args.json {
        outln!("{json}")?;
    } else {
        print_human(result, args.fast)?;
        let m = &materials.mechanics;
        outln!(
            "skin: needle set '{}' ({:.3} N/mm), finger set '{}' ({:.3} N/mm); forces {}",
            m.needle.set,
            m.needle.stiffness_n_per_mm,
            m.finger.set,
            m.finger.stiffness_n_per_mm,
            result.mapping.describe()
        )?;
        if let Some(r) = json.get("record") {
            let text = |k: &str| r[k].as_str().unwrap_or_default().to_owned();
            outln!(
                "recorded: procedure {} of {} in {} (with its session log)",
                r["id"],
                text("trainee"),
                text("db")
            )?;
        }
    }
    recorded.map(|_| ())
}

/// `--quality` as clap reads it.
pub fn parse_quality(text: &str) -> Result<clem_render::QualityChoice, String> {
    text.parse()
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
    refuse_display_options(args, mode)
}

/// Refuses the window's display options (`--stereo`, `--skin-opacity`) in a run without one.
fn refuse_display_options(args: &SimArgs, mode: &str) -> Result<()> {
    if args.stereo.is_some() {
        bail!("--stereo has no effect with {mode} (no window); leave it out");
    }
    if args.skin_opacity.is_some() {
        bail!("--skin-opacity has no effect with {mode} (no window); leave it out");
    }
    if args.quality.is_some() {
        bail!("--quality has no effect with {mode} (no window); leave it out");
    }
    Ok(())
}

/// Opens the trainer window.
/// Opens the trainer window; with `replay`, it starts by playing that session log back.
pub fn run_window(args: &SimArgs, replay: Option<clem_app::ReplaySource>) -> Result<()> {
    let device = parse_device(&args.device)?;
    let stereo_name = args.stereo.as_deref().unwrap_or("mono");
    let stereo = clem_render::StereoMode::parse(stereo_name).with_context(|| {
        format!("--stereo '{stereo_name}': expected mono, anaglyph, side-by-side or top-bottom")
    })?;
    let skin_opacity = args.skin_opacity.unwrap_or(1.0);
    if !(0.0..=1.0).contains(&skin_opacity) {
        bail!("--skin-opacity {skin_opacity}: must be within 0 to 1");
    }
    let materials = choose_materials(args.params.as_deref(), &args.needle_set, &args.finger_set)?;
    clem_app::run_trainer(clem_app::TrainerOptions {
        scene: crate::patient_cmd::scene_dir(args.scene.as_deref(), args.patient)?,
        ct: args.ct.clone(),
        device,
        device_model: args.device_model,
        materials: Some(materials),
        stereo,
        skin_opacity,
        quality: args.quality.unwrap_or_default(),
        records: clem_app::RecordsOptions {
            trainee: args.trainee.clone(),
            db: args.db.clone(),
            params_file: args.params.clone(),
            patient: args.patient,
            device: args.device.clone(),
        },
        replay,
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
    let safety = &r.safety;
    json["safety"] = serde_json::json!({
        "trips": safety
            .trips
            .iter()
            .map(|t| serde_json::json!({"time_s": t.time_s, "cause": t.cause.name()}))
            .collect::<Vec<_>>(),
        "trip_count": safety.trip_count,
        "stale_periods": safety.stale_periods,
        "max_rendered_force_n": safety.max_rendered_force_n,
        "non_finite_forces": safety.non_finite_forces,
        "peers_rejected": 0,
    });
    let mapping = &r.mapping;
    json["mapping"] = serde_json::json!({
        "device": mapping.device,
        "needle_scale": mapping.needle_scale,
        "finger_scale": mapping.finger_scale,
        "knee_depth_mm": mapping.knee_depth_mm,
        "finger_bone_stiffness_n_per_mm": mapping.finger_bone_stiffness_n_per_mm,
        "needle_bone_stiffness_n_per_mm": mapping.needle_bone_stiffness_n_per_mm,
        "description": mapping.describe(),
    });
    json["frames"] = serde_json::json!(r.frames);
    json["deform_p50_us"] = serde_json::json!(r.deform_p50_us);
    json["dropped_records"] = serde_json::json!(r.dropped_records);
    json["log"] = serde_json::json!(r.log.as_ref().map(|p| p.display().to_string()));
    json["trace"] = serde_json::json!(r.trace.as_ref().map(|t| serde_json::json!({
        "path": t.path.display().to_string(),
        "rows": t.rows,
        "missing_facts": t.missing_facts,
    })));
    json
}

fn print_human(r: &RunResult, simulated: bool) -> Result<()> {
    let m = &r.metrics;
    outln!("outcome: {}  (score {:.0})", m.outcome().name(), m.score())?;
    outln!(
        "attempts {}, redirections {}, max depth {:.1} mm, complications: {}",
        m.attempts,
        m.redirections,
        m.max_depth_mm,
        match m.complications().as_slice() {
            [] => "none".to_owned(),
            c => c.join(", "),
        }
    )?;
    if let Some(t) = m.time_to_flashback_s() {
        outln!("time to flashback {t:.2} s")?;
    }
    if let (Some(a), Some(n)) = (m.angle_to_skin_deg, m.angle_to_notch_deg) {
        outln!("needle {a:.0}° to the skin, {n:.0}° from the direction to the sternal notch")?;
    }
    if simulated {
        outln!(
            "clock: simulated, {} ticks of 1 ms as fast as the CPU allows (no servo timing)",
            r.servo.ticks
        )?;
    } else {
        outln!(
            "servo {:.1} Hz, period error p99 {:.1} µs, {} overruns, tick compute p99 {:.1} µs",
            r.servo.rate_hz,
            r.servo.period_error_p99_us,
            r.servo.overruns,
            r.servo.compute_p99_us
        )?;
    }
    let causes: Vec<String> = r
        .safety
        .trips
        .iter()
        .map(|t| format!("{} at {:.3} s", t.cause, t.time_s))
        .collect();
    outln!(
        "safety: largest force to the device {:.2} N, {} trips{}, {} stale periods",
        r.safety.max_rendered_force_n,
        r.safety.trip_count,
        if causes.is_empty() {
            String::new()
        } else {
            format!(" ({})", causes.join(", "))
        },
        r.safety.stale_periods
    )?;
    if let Some(log) = &r.log {
        outln!("log: {}", log.display())?;
    }
    if let Some(t) = &r.trace {
        outln!("trace: {} ({} rows)", t.path.display(), t.rows)?;
    }
    Ok(())
}

fn run_replay(args: &SimArgs, path: &Path) -> Result<()> {
    let path = &crate::paths::input_file(path, "--replay", "session log", Some("session.jsonl"))?;
    let log = read_log(path)?;
    let scene_dir = match (&args.scene, log.header.scene.as_str()) {
        (Some(dir), _) => Some(dir.clone()),
        (None, "builtin") => None,
        (None, dir) => Some(PathBuf::from(dir)),
    };
    let (scene, _) = load_scene(scene_dir.as_deref())?;
    let (config, _) = session_config(args)?;
    let metrics = replay(&scene, &log, config).with_context(|| path.display().to_string())?;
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
        outln!("{json}")?;
    } else {
        outln!(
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
        )?;
        match matches {
            Some(true) => outln!("identical to the recorded summary")?,
            Some(false) => outln!("DIFFERS from the recorded summary")?,
            None => outln!("the log has no summary (the run did not end normally)")?,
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
