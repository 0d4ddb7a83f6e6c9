//! `clem records`: the training records (list, report, replay, export), and the recording of
//! each `clem sim --headless --trainee NAME` procedure at its end.

use crate::sim_cmd::SimArgs;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use clem_records::report::{CusumParams, Report};
use clem_records::{Filter, Location, Records};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// `clem records --help`'s examples.
pub const HELP: &str = "\
The database: --db FILE|URL (a SQLite file, or postgres://USER@HOST/DB for a lab's shared
server), else CLEM_DB, else $XDG_DATA_HOME/clem/records.sqlite. Procedures are recorded by
`clem sim --headless --trainee NAME`.

Examples:
  # Every procedure of one trainee, oldest first
  clem records list --trainee ann
  # Her learning curves, complication rates and CUSUM as one HTML page, and the table as CSV
  clem records report --trainee ann --out ann.html --csv ann.csv
  # Procedure 3 recomputed from its stored session log, as JSON
  clem records replay 3 --json";

/// Arguments of `clem records`.
#[derive(Debug, Args)]
pub struct RecordsArgs {
    /// The records database: a SQLite file or a postgres:// URL (else CLEM_DB, else
    /// $XDG_DATA_HOME/clem/records.sqlite).
    #[arg(long, global = true, value_name = "FILE|URL")]
    pub db: Option<String>,
    /// What to do.
    #[command(subcommand)]
    pub command: RecordsCommand,
}

/// The `clem records` commands.
#[derive(Debug, Subcommand)]
pub enum RecordsCommand {
    /// List procedures in the order they started.
    List(ListArgs),
    /// One trainee's report: learning curves, complication rates, CUSUM, trend (HTML).
    Report(ReportArgs),
    /// Watch a recorded procedure again in the window (its stored session log played back,
    /// the skin see-through, the needle's path drawn), or with --json recompute it headless
    /// (as `clem sim --replay`).
    Replay(ReplayArgs),
    /// Every column of the procedures as CSV.
    Export(ExportArgs),
}

/// `clem records list`.
#[derive(Debug, Args)]
pub struct ListArgs {
    /// Only this trainee's procedures.
    #[arg(long)]
    pub trainee: Option<String>,
    /// Only those started on or after this UTC date: YYYY-MM-DD, optionally with THH:MM or
    /// THH:MM:SS.
    #[arg(long, value_name = "DATE")]
    pub since: Option<String>,
    /// Print one JSON object: {"procedures": [...]}.
    #[arg(long)]
    pub json: bool,
}

/// `clem records report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The trainee.
    #[arg(long)]
    pub trainee: String,
    /// The HTML page to write.
    #[arg(long, value_name = "FILE.html")]
    pub out: PathBuf,
    /// Also write the per-procedure table (with the CUSUM) as CSV.
    #[arg(long, value_name = "FILE.csv")]
    pub csv: Option<PathBuf>,
    /// Only procedures started on or after this UTC date.
    #[arg(long, value_name = "DATE")]
    pub since: Option<String>,
    /// The CUSUM's acceptable failure rate p0.
    #[arg(long, default_value_t = 0.10, value_parser = crate::parse::finite)]
    pub acceptable: f64,
    /// The CUSUM's unacceptable failure rate p1.
    #[arg(long, default_value_t = 0.20, value_parser = crate::parse::finite)]
    pub unacceptable: f64,
    /// The CUSUM's type I risk α.
    #[arg(long, default_value_t = 0.10, value_parser = crate::parse::finite)]
    pub alpha: f64,
    /// The CUSUM's type II risk β.
    #[arg(long, default_value_t = 0.10, value_parser = crate::parse::finite)]
    pub beta: f64,
}

/// `clem records replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The procedure's id (`clem records list`).
    pub id: i64,
    /// Print one JSON object (the keys of `clem sim --replay --json`).
    #[arg(long)]
    pub json: bool,
    /// Write the stored session log (JSON Lines) here.
    #[arg(long, value_name = "FILE.jsonl")]
    pub save_log: Option<PathBuf>,
}

/// `clem records export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The CSV file to write.
    #[arg(long, value_name = "FILE.csv")]
    pub csv: PathBuf,
    /// Only this trainee's procedures.
    #[arg(long)]
    pub trainee: Option<String>,
    /// Only those started on or after this UTC date.
    #[arg(long, value_name = "DATE")]
    pub since: Option<String>,
}

/// Runs `clem records`.
pub fn run(args: &RecordsArgs) -> Result<()> {
    let location = Location::resolve(args.db.as_deref())?;
    match &args.command {
        RecordsCommand::List(a) => list(&location, a),
        RecordsCommand::Report(a) => report(&location, a),
        RecordsCommand::Replay(a) => replay(&location, a),
        RecordsCommand::Export(a) => export(&location, a),
    }
}

/// The database for a command that reads: a SQLite file that does not exist yet is refused
/// rather than created empty.
fn open_to_read(location: &Location) -> Result<Records> {
    if let Some(path) = location.path()
        && !path.exists()
    {
        bail!(
            "{}: no records database there yet (clem sim --headless --trainee NAME records procedures; --db or CLEM_DB picks another)",
            path.display()
        );
    }
    Ok(Records::open(location)?)
}

fn filter(trainee: Option<&str>, since: Option<&str>) -> Result<Filter> {
    Ok(Filter {
        trainee: trainee.map(str::to_owned),
        since: since.map(clem_records::parse_since).transpose()?,
    })
}

fn list(location: &Location, a: &ListArgs) -> Result<()> {
    let filter = filter(a.trainee.as_deref(), a.since.as_deref())?;
    let mut records = open_to_read(location)?;
    let procedures = records.list(&filter)?;
    if a.json {
        let list: Vec<serde_json::Value> = procedures.iter().map(|p| p.to_json()).collect();
        outln!(
            "{}",
            serde_json::json!({"db": location.display(), "procedures": list})
        )?;
        return Ok(());
    }
    if procedures.is_empty() {
        outln!("no procedures in {}", location.display())?;
        return Ok(());
    }
    outln!(
        "{:>5}  {:<24}  {:<16}  {:<18}  {:>8}  {:>11}  {:>5}",
        "id",
        "started (UTC)",
        "trainee",
        "outcome",
        "passes",
        "flashback",
        "score"
    )?;
    for p in &procedures {
        let q = &p.procedure;
        outln!(
            "{:>5}  {:<24}  {:<16}  {:<18}  {:>8}  {:>11}  {:>5.0}",
            p.id,
            q.started_at,
            q.trainee,
            q.outcome,
            q.attempts,
            q.time_to_flashback_s
                .map(|t| format!("{t:.2} s"))
                .unwrap_or_else(|| "-".to_owned()),
            q.score
        )?;
    }
    Ok(())
}

fn report(location: &Location, a: &ReportArgs) -> Result<()> {
    crate::paths::output_file(&a.out, "--out", &["html", "htm"])?;
    if let Some(csv) = &a.csv {
        crate::paths::output_file(csv, "--csv", &["csv"])?;
    }
    let params = CusumParams {
        acceptable: a.acceptable,
        unacceptable: a.unacceptable,
        alpha: a.alpha,
        beta: a.beta,
    };
    params.validate()?;
    let mut filter = filter(Some(&a.trainee), a.since.as_deref())?;
    filter.trainee = Some(a.trainee.clone());
    let mut records = open_to_read(location)?;
    let procedures = records.list(&filter)?;
    if procedures.is_empty() {
        bail!(
            "--trainee '{}': no procedures in {} (clem records list shows who is there)",
            a.trainee,
            location.display()
        );
    }
    let report = Report::new(&a.trainee, procedures, params)?;
    let html = clem_records::report_html(&report, &location.display(), &clem_records::now_utc());
    std::fs::write(&a.out, html).with_context(|| format!("cannot write {}", a.out.display()))?;
    if let Some(csv) = &a.csv {
        std::fs::write(csv, report.csv())
            .with_context(|| format!("cannot write {}", csv.display()))?;
    }
    outln!(
        "report of {} ({} procedures, success {:.0} %, CUSUM {:.2}) written to {}",
        a.trainee,
        report.procedures.len(),
        100.0 * report.overall.success_rate,
        report.cusum.last().copied().unwrap_or(0.0),
        a.out.display()
    )?;
    Ok(())
}

fn export(location: &Location, a: &ExportArgs) -> Result<()> {
    crate::paths::output_file(&a.csv, "--csv", &["csv"])?;
    let filter = filter(a.trainee.as_deref(), a.since.as_deref())?;
    let mut records = open_to_read(location)?;
    let procedures = records.list(&filter)?;
    std::fs::write(&a.csv, clem_records::report::export_csv(&procedures))
        .with_context(|| format!("cannot write {}", a.csv.display()))?;
    outln!(
        "{} procedures written to {}",
        procedures.len(),
        a.csv.display()
    )?;
    Ok(())
}

fn replay(location: &Location, a: &ReplayArgs) -> Result<()> {
    let mut records = open_to_read(location)?;
    let Some(stored) = records.get(a.id)? else {
        bail!("procedure {}: not in {}", a.id, location.display());
    };
    let Some(log) = records.log(a.id)? else {
        bail!(
            "procedure {}: no session log was stored with it, nothing to replay",
            a.id
        );
    };
    if let Some(path) = &a.save_log {
        std::fs::write(path, &log.jsonl)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let temp =
        std::env::temp_dir().join(format!("clem-replay-{}-{}.jsonl", std::process::id(), a.id));
    std::fs::write(&temp, &log.jsonl)
        .with_context(|| format!("cannot write {}", temp.display()))?;
    let mut sim = SimArgs::trainer_defaults();
    sim.replay = Some(temp.clone());
    sim.json = a.json;
    let p = &stored.procedure;
    if let Some(model) = p.device_model.as_deref() {
        sim.device_model = clem_haptics::DeviceModel::from_name(model)
            .with_context(|| format!("procedure {}: unknown device model '{model}'", a.id))?;
    }
    if let Some(params) = p
        .params
        .as_deref()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(t).ok())
    {
        sim.params = params["file"].as_str().map(PathBuf::from);
        if sim.params.is_some() {
            if let Some(set) = params["needle"]["set"].as_str() {
                sim.needle_set = set.to_owned();
            }
            if let Some(set) = params["finger"]["set"].as_str() {
                sim.finger_set = set.to_owned();
            }
        }
    }
    if !a.json {
        // In the window: the recorded log played back on the scene it was recorded on.
        outln!(
            "procedure {} of {} ({}, {}): replaying it in the window",
            stored.id,
            p.trainee,
            p.started_at,
            p.outcome
        )?;
        let result = clem_sim::read_log(&temp)
            .with_context(|| format!("procedure {}: its stored session log", a.id))
            .and_then(|log| {
                if log.header.scene != "builtin" {
                    sim.scene = Some(PathBuf::from(&log.header.scene));
                }
                sim.replay = None;
                let source = clem_app::ReplaySource {
                    log: temp.clone(),
                    label: format!("procedure {} of {}", stored.id, p.trainee),
                };
                crate::sim_cmd::run_window(&sim, Some(source))
            });
        let _ = std::fs::remove_file(&temp);
        return result.with_context(|| {
            format!(
                "procedure {} (clem records replay {} --json recomputes it without a window)",
                a.id, a.id
            )
        });
    }
    let result = crate::sim_cmd::run(&sim);
    let _ = std::fs::remove_file(&temp);
    result?;
    Ok(())
}

// ---- recording from clem sim --------------------------------------------------------------

/// What a run that records was started with.
struct Recording {
    location: Location,
    started_at: String,
    scene: String,
    temp_log: Option<PathBuf>,
}

static RECORDING: OnceLock<Recording> = OnceLock::new();

/// Called as a headless run is set up (before it starts): with `--trainee`, checks the
/// records database (a refusal stops the run before it starts), notes the start time and the
/// scene, and returns where to write the session log when `--out` gives none (a temporary
/// file, stored in the database and removed at the end).
pub fn prepare_recording(args: &SimArgs, scene_label: &str) -> Result<Option<PathBuf>> {
    let Some(trainee) = &args.trainee else {
        return Ok(None);
    };
    if trainee.trim().is_empty() {
        bail!("--trainee '{trainee}': give the trainee's name");
    }
    let location = Location::resolve(args.db.as_deref())?;
    Records::open(&location)?;
    let temp_log = args
        .out
        .is_none()
        .then(|| std::env::temp_dir().join(format!("clem-{}-session.jsonl", std::process::id())));
    let _ = RECORDING.set(Recording {
        location,
        started_at: clem_records::now_utc(),
        scene: scene_label.to_owned(),
        temp_log: temp_log.clone(),
    });
    Ok(temp_log)
}

/// Records the finished run (`summary`: its result JSON) for `--trainee`; returns
/// `{"id", "trainee", "db"}`, or `None` without `--trainee`.
pub fn record_run(
    args: &SimArgs,
    log: Option<&Path>,
    summary: &serde_json::Value,
) -> Result<Option<serde_json::Value>> {
    let (Some(trainee), Some(rec)) = (&args.trainee, RECORDING.get()) else {
        return Ok(None);
    };
    let run = clem_app::RunInfo {
        trainee: trainee.clone(),
        started_at: rec.started_at.clone(),
        scene: rec.scene.clone(),
        patient: args.patient,
        device: args.device.clone(),
        device_model: args.device_model.name().to_owned(),
    };
    let temporary = log.is_some() && log == rec.temp_log.as_deref();
    let result = clem_app::record_procedure(&rec.location, &run, summary, log, temporary);
    if let Some(temp) = &rec.temp_log {
        let _ = std::fs::remove_file(temp);
    }
    let id = result?;
    Ok(Some(serde_json::json!({
        "id": id,
        "trainee": trainee,
        "db": rec.location.display(),
    })))
}
