//! `clem records` and `clem sim --headless --trainee`: what a supervisor gets, on SQLite and on
//! the PostgreSQL that `.ci/run` starts (`CLEM_TEST_PG`; without it those tests print that
//! they skip).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use clem_records::{Location, Procedure, Records};
use common::example;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What one run of `clem` gave.
struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

/// `clem` with `args`, `CLEM_DB` unset (the location comes from `--db`) and `XDG_DATA_HOME`
/// at `data` when given.
fn command(args: &[&str], data: Option<&Path>) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_clem"));
    c.args(args).env_remove("CLEM_DB");
    if let Some(d) = data {
        c.env("XDG_DATA_HOME", d);
    }
    c
}

fn clem(args: &[&str]) -> Run {
    run(&mut command(args, None))
}

fn run(c: &mut Command) -> Run {
    let out = c.output().expect("clem runs");
    Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn json(r: &Run) -> serde_json::Value {
    assert_eq!(r.code, 0, "stderr: {}", r.stderr);
    serde_json::from_str(r.stdout.trim()).expect("one JSON object on stdout")
}

/// Asserts a refusal: non-zero exit, one line on stderr with every needle, no panic.
fn refused(r: &Run, needles: &[&str]) -> String {
    assert_ne!(r.code, 0, "should fail; stdout: {}", r.stdout);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    let lines: Vec<&str> = r.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{:?}", r.stderr);
    for n in needles {
        assert!(lines[0].contains(n), "'{}' lacks '{n}'", lines[0]);
    }
    lines[0].to_owned()
}

/// `clem sim --headless --fast` of `script` recorded for `trainee` in `db`.
fn scripted(script: &str, trainee: &str, db: &str) -> Command {
    command(
        &[
            "sim",
            "--headless",
            "--fast",
            "--script",
            &example(script),
            "--trainee",
            trainee,
            "--db",
            db,
            "--json",
        ],
        None,
    )
}

/// The procedures `clem records list --json` gives for `db` (and `extra` options).
fn listed(db: &str, extra: &[&str]) -> Vec<serde_json::Value> {
    let mut args = vec!["records", "list", "--db", db, "--json"];
    args.extend_from_slice(extra);
    json(&clem(&args))["procedures"]
        .as_array()
        .expect("procedures")
        .clone()
}

/// A fresh database per test: a SQLite file in `dir`, or a new database on `CLEM_TEST_PG`.
fn fresh(backend: Backend, dir: &Path, name: &str) -> Option<String> {
    match backend {
        Backend::Sqlite => Some(dir.join(format!("{name}.sqlite")).display().to_string()),
        Backend::Postgres => {
            let Some(base) = std::env::var("CLEM_TEST_PG").ok().filter(|u| !u.is_empty()) else {
                println!("skipping: CLEM_TEST_PG not set");
                return None;
            };
            let db = format!("clem_cli_{name}");
            let mut admin = postgres::Client::connect(&base, postgres::NoTls).unwrap();
            admin
                .batch_execute(&format!("DROP DATABASE IF EXISTS {db} WITH (FORCE)"))
                .unwrap();
            admin
                .batch_execute(&format!("CREATE DATABASE {db}"))
                .unwrap();
            let head = base.split('?').next().unwrap();
            let cut = head
                .rfind('/')
                .filter(|&i| i > head.find("://").unwrap() + 2);
            Some(format!("{}/{db}", &head[..cut.unwrap_or(head.len())]))
        }
    }
}

#[derive(Clone, Copy)]
enum Backend {
    Sqlite,
    Postgres,
}

macro_rules! both_backends {
    ($name:ident, $body:ident) => {
        mod $name {
            #[test]
            fn sqlite() {
                let dir = tempfile::tempdir().unwrap();
                if let Some(db) =
                    super::fresh(super::Backend::Sqlite, dir.path(), stringify!($name))
                {
                    super::$body(&db, dir.path());
                }
            }
            #[test]
            fn postgres() {
                let dir = tempfile::tempdir().unwrap();
                if let Some(db) =
                    super::fresh(super::Backend::Postgres, dir.path(), stringify!($name))
                {
                    super::$body(&db, dir.path());
                }
            }
        }
    };
}

both_backends!(two_trainees, two_trainees_listed_apart_and_in_order);
both_backends!(report, report_numbers_from_known_procedures);
both_backends!(sigkill, a_killed_run_keeps_every_finished_procedure);
both_backends!(two_processes, two_processes_writing_at_once_keep_both);

fn known(trainee: &str, day: usize, outcome: &str, score: f64, ttf: Option<f64>) -> Procedure {
    Procedure {
        trainee: trainee.to_owned(),
        started_at: format!("2026-11-{day:02}T09:30:00.000Z"),
        scene: "builtin".to_owned(),
        outcome: outcome.to_owned(),
        complications: match outcome {
            "arterial_puncture" | "pneumothorax" => vec![outcome.to_owned()],
            _ => Vec::new(),
        },
        attempts: 1,
        max_depth_mm: 40.0,
        time_to_flashback_s: ttf,
        score,
        ..Procedure::default()
    }
}

fn two_trainees_listed_apart_and_in_order(db: &str, dir: &Path) {
    // Ann's failure, then her success, as clem sim records them; Bob's in between, and one
    // of Bob's from an earlier day written afterwards.
    let ann1 = json(&run(&mut scripted("artery.toml", "ann", db)));
    assert_eq!(ann1["outcome"], "arterial_puncture");
    let bob1 = json(&run(&mut scripted("infraclavicular.toml", "bob", db)));
    let ann2 = json(&run(&mut scripted("infraclavicular.toml", "ann", db)));
    assert_eq!(ann2["outcome"], "success");
    let mut records = Records::open(&Location::parse(db).unwrap()).unwrap();
    records
        .record(&known("bob", 1, "pneumothorax", 0.0, None))
        .unwrap();
    drop(records);

    let ann = listed(db, &["--trainee", "ann"]);
    assert_eq!(ann.len(), 2);
    assert!(ann.iter().all(|p| p["trainee"] == "ann"));
    assert_eq!(ann[0]["id"], ann1["record"]["id"]);
    assert_eq!(ann[1]["id"], ann2["record"]["id"]);
    assert_eq!(ann[0]["outcome"], "arterial_puncture");
    assert_eq!(
        ann[0]["complications"],
        serde_json::json!(["arterial_puncture"])
    );
    assert_eq!(ann[0]["score"], 0.0);
    assert_eq!(ann[1]["outcome"], "success");
    assert_eq!(ann[1]["score"], ann2["score"]);
    assert_eq!(ann[1]["attempts"], ann2["attempts"]);
    assert_eq!(ann[1]["time_to_flashback_s"], ann2["time_to_flashback_s"]);
    assert!(ann[0]["started_at"].as_str() < ann[1]["started_at"].as_str());
    for key in ["patient", "log"] {
        assert!(ann[1].get(key).is_some(), "no {key}: {}", ann[1]);
    }
    assert!(ann[1]["log"]["stored_bytes"].as_u64().unwrap() > 1000);
    let bob = listed(db, &["--trainee", "bob"]);
    let bob_outcomes: Vec<&str> = bob.iter().map(|p| p["outcome"].as_str().unwrap()).collect();
    // The earlier day's comes first though it was written last.
    assert_eq!(bob_outcomes, ["pneumothorax", "success"]);
    assert_eq!(bob[1]["id"], bob1["record"]["id"]);
    assert_eq!(listed(db, &[]).len(), 4);
    assert_eq!(listed(db, &["--since", "2026-11-02"]).len(), 3);
    // The human table: one header, one line per procedure.
    let text = clem(&["records", "list", "--db", db, "--trainee", "ann"]);
    assert_eq!(text.code, 0, "{}", text.stderr);
    assert_eq!(text.stdout.lines().count(), 3, "{}", text.stdout);
    assert!(
        text.stdout
            .lines()
            .nth(1)
            .unwrap()
            .contains("arterial_puncture")
    );

    // The recorded procedure replays to what was recorded.
    let id = ann[1]["id"].to_string();
    let replayed = json(&clem(&["records", "replay", &id, "--db", db, "--json"]));
    assert_eq!(replayed["matches_recorded"], true);
    assert_eq!(replayed["score"], ann2["score"]);
    let missing = clem(&["records", "replay", "9999", "--db", db]);
    refused(&missing, &["procedure 9999", "not in"]);

    // Export: a header and a row per procedure.
    let csv = dir.join("all.csv");
    let out = clem(&[
        "records",
        "export",
        "--db",
        db,
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 5);
    assert!(
        text.lines()
            .next()
            .unwrap()
            .starts_with("id,trainee,started_at,")
    );
}

fn report_numbers_from_known_procedures(db: &str, dir: &Path) {
    let mut records = Records::open(&Location::parse(db).unwrap()).unwrap();
    // F S S F S, then five successes (as in clem-records' own test).
    let seq = [
        ("arterial_puncture", 0.0, None),
        ("success", 70.0, Some(8.0)),
        ("success", 85.0, Some(6.0)),
        ("pneumothorax", 0.0, None),
        ("success", 90.0, Some(4.0)),
        ("success", 95.0, Some(3.0)),
        ("success", 100.0, Some(3.0)),
        ("success", 100.0, Some(2.0)),
        ("success", 100.0, Some(2.5)),
        ("success", 100.0, Some(2.5)),
    ];
    for (i, (outcome, score, ttf)) in seq.into_iter().enumerate() {
        records
            .record(&known("cy", i + 1, outcome, score, ttf))
            .unwrap();
    }
    records
        .record(&known("dan", 3, "success", 100.0, Some(1.0)))
        .unwrap();
    drop(records);
    let html = dir.join("cy.html");
    let csv = dir.join("cy.csv");
    let r = clem(&[
        "records",
        "report",
        "--db",
        db,
        "--trainee",
        "cy",
        "--out",
        html.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let table = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 10, "dan's procedure is not cy's");
    // By hand: s = ln(0.9/0.8) / ln(1.8) = 0.145245; C_n = failures so far − n s.
    let s = 0.145_245;
    let mut failures = 0.0;
    for (i, row) in rows.iter().enumerate() {
        if seq[i].0 != "success" {
            failures += 1.0;
        }
        let want = failures - (i as f64 + 1.0) * s;
        let got: f64 = row[10].parse().unwrap();
        assert!(
            (got - want).abs() < 1e-4,
            "procedure {}: {got} vs {want}",
            i + 1
        );
        assert_eq!(row[3], seq[i].0);
    }
    assert_eq!(rows[0][10], "0.8548");
    assert_eq!(rows[3][10], "1.4190");
    assert_eq!(rows[9][10], "0.5476");
    let page = std::fs::read_to_string(&html).unwrap();
    // Self-contained: four inline plots, nothing fetched.
    assert_eq!(page.matches("<svg").count(), 4);
    assert!(!page.contains("<script") && !page.contains("src=\"http"));
    for needle in [
        "Training record: cy",
        "10 procedures",
        "p0 = 10 %, unacceptable p1 = 20 %, risks α = 0.1, β = 0.1",
        "= 0.1452",
        "= 2.7095",
        "Bolsin",
        // The trend against the first five: (0 + 70 + 85 + 0 + 90) / 5 = 49 → 99.
        "mean score 49.0 → 99.0 (+50.0)",
        "time to flashback 6.0 s → 2.6 s (−3.4 s)",
        "complications 40 % → 0 %",
        "no decision",
    ] {
        assert!(page.contains(needle), "the report lacks '{needle}'");
    }
    // The complication rates row of the first five: 60 % success, 40 %, 20 %, 20 %.
    assert!(
        page.contains(
            "<th>first 5</th><td>5</td><td>60 %</td><td>40 %</td><td>20 %</td><td>20 %</td>"
        ),
        "first-five row"
    );
    let none = clem(&[
        "records",
        "report",
        "--db",
        db,
        "--trainee",
        "zed",
        "--out",
        html.to_str().unwrap(),
    ]);
    refused(&none, &["zed", "no procedures"]);
    let bad = clem(&[
        "records",
        "report",
        "--db",
        db,
        "--trainee",
        "cy",
        "--out",
        html.to_str().unwrap(),
        "--acceptable",
        "0.3",
    ]);
    refused(&bad, &["acceptable"]);
}

fn a_killed_run_keeps_every_finished_procedure(db: &str, dir: &Path) {
    for script in ["infraclavicular.toml", "artery.toml"] {
        let r = run(&mut scripted(script, "kay", db));
        assert_eq!(r.code, 0, "{}", r.stderr);
    }
    // A third procedure in real time (about 9 s planned), killed mid-way: once its session log
    // shows the servo running.
    let out = dir.join("killed");
    let mut child = command(
        &[
            "sim",
            "--headless",
            "--script",
            &example("infraclavicular.toml"),
            "--trainee",
            "kay",
            "--db",
            db,
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let start = Instant::now();
    common::wait_until_running(&out.join("session.jsonl"));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before it was killed"
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(start.elapsed() < Duration::from_secs(9));
    let kay = listed(db, &["--trainee", "kay"]);
    let outcomes: Vec<&str> = kay.iter().map(|p| p["outcome"].as_str().unwrap()).collect();
    assert_eq!(outcomes, ["success", "arterial_puncture"]);
    // The database is whole (a SQLite file passes its integrity check on opening) and takes
    // the next procedure.
    let r = run(&mut scripted("infraclavicular.toml", "kay", db));
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(listed(db, &["--trainee", "kay"]).len(), 3);
}

fn two_processes_writing_at_once_keep_both(db: &str, _dir: &Path) {
    // Twice, two runs started together (the first pair also creates the database).
    for round in 0..2 {
        let children: Vec<_> = ["lee", "max"]
            .into_iter()
            .map(|who| {
                scripted("infraclavicular.toml", who, db)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "round {round}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    assert_eq!(listed(db, &["--trainee", "lee"]).len(), 2);
    assert_eq!(listed(db, &["--trainee", "max"]).len(), 2);
    let ids: std::collections::BTreeSet<i64> = listed(db, &[])
        .iter()
        .map(|p| p["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids.len(), 4);
}

#[test]
fn a_damaged_or_foreign_file_is_refused_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let notes = dir.path().join("notes.sqlite");
    std::fs::write(&notes, "not a database\n".repeat(100)).unwrap();
    let before = std::fs::read(&notes).unwrap();
    let db = notes.to_str().unwrap();
    refused(
        &clem(&["records", "list", "--db", db]),
        &[db, "not a clem records database", "left untouched"],
    );
    // A recording run refuses before it starts: no result printed.
    let r = run(&mut scripted("infraclavicular.toml", "ann", db));
    refused(&r, &[db, "not a clem records database"]);
    assert!(r.stdout.is_empty(), "{}", r.stdout);
    assert_eq!(std::fs::read(&notes).unwrap(), before);

    // A clem file from a newer schema.
    let newer = dir.path().join("newer.sqlite");
    drop(Records::open(&Location::Sqlite(newer.clone())).unwrap());
    {
        let c = rusqlite::Connection::open(&newer).unwrap();
        c.execute_batch("INSERT INTO clem_schema VALUES (7, 'later'); PRAGMA user_version = 7;")
            .unwrap();
    }
    let before = std::fs::read(&newer).unwrap();
    refused(
        &clem(&["records", "list", "--db", newer.to_str().unwrap()]),
        &["newer clem", "schema 7"],
    );
    assert_eq!(std::fs::read(&newer).unwrap(), before);
}

#[test]
fn the_default_location_and_clem_db() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let r = run(&mut command(
        &[
            "sim",
            "--headless",
            "--fast",
            "--script",
            &example("infraclavicular.toml"),
            "--trainee",
            "ann",
        ],
        Some(&data),
    ));
    assert_eq!(r.code, 0, "{}", r.stderr);
    let file = data.join("clem").join("records.sqlite");
    assert!(file.is_file(), "{}", file.display());
    assert!(
        r.stdout.contains("recorded: procedure 1 of ann in"),
        "{}",
        r.stdout
    );
    let listed = run(&mut command(&["records", "list", "--json"], Some(&data)));
    assert_eq!(json(&listed)["procedures"].as_array().unwrap().len(), 1);
    // CLEM_DB overrides the default, --db overrides CLEM_DB; reading does not create a file.
    let other = dir.path().join("other.sqlite");
    let mut c = command(&["records", "list", "--json"], Some(&data));
    c.env("CLEM_DB", &other);
    refused(
        &run(&mut c),
        &["other.sqlite", "no records database there yet"],
    );
    assert!(!other.exists());
    drop(Records::open(&Location::Sqlite(other.clone())).unwrap());
    let mut c = command(&["records", "list", "--json"], Some(&data));
    c.env("CLEM_DB", &other);
    assert_eq!(
        json(&run(&mut c))["procedures"].as_array().unwrap().len(),
        0
    );
    let mut c = command(
        &["records", "list", "--json", "--db", file.to_str().unwrap()],
        Some(&data),
    );
    c.env("CLEM_DB", &other);
    assert_eq!(
        json(&run(&mut c))["procedures"].as_array().unwrap().len(),
        1
    );
}

#[test]
fn bad_options_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("r.sqlite");
    let db = db.to_str().unwrap();
    refused(
        &clem(&["records", "list", "--db", db, "--since", "yesterday"]),
        &["--since 'yesterday'", "YYYY-MM-DD"],
    );
    refused(
        &clem(&["records", "list", "--db", "mysql://h/db"]),
        &["mysql://h/db", "scheme"],
    );
    let folder: PathBuf = dir.path().to_path_buf();
    refused(
        &clem(&["records", "list", "--db", folder.to_str().unwrap()]),
        &["a folder"],
    );
    refused(
        &clem(&[
            "sim",
            "--headless",
            "--fast",
            "--script",
            &example("infraclavicular.toml"),
            "--trainee",
            " ",
            "--db",
            db,
        ]),
        &["--trainee"],
    );
}

/// One insertion step of a demo script: aim at `aim` (offset by `offset` mm) at `speed`
/// mm/s, `depth` mm past the skin.
fn insert(aim: &str, offset: [f64; 3], speed: f64, depth: f64) -> String {
    format!(
        "[[step]]\naction = \"insert\"\nentry = \"insertion_site\"\naim = \"{aim}\"\n\
         aim_offset_mm = [{}, {}, {}]\nspeed_mm_s = {speed}\ndepth_mm = {depth}\n\n",
        offset[0], offset[1], offset[2]
    )
}

/// A pass that stops short of the vein (15 mm, aimed 15 mm off) and comes back out.
fn missed_pass(speed: f64) -> String {
    format!(
        "{}[[step]]\naction = \"withdraw\"\nspeed_mm_s = 10.0\n\n",
        insert("vein_target", [0.0, 0.0, 15.0], speed, 15.0)
    )
}

/// docs/records-report.html: twenty scripted procedures of one trainee, improving (early
/// complications, extra passes, steep and slow needles; later single clean passes, faster),
/// each a real `clem sim --headless --fast` run recorded in a fresh database, then `clem
/// records report`. Run with `cargo test -p clem --test records_cli -- --ignored
/// docs_report`.
#[test]
#[ignore = "writes docs/records-report.html"]
fn docs_report() {
    let dir = tempfile::tempdir().unwrap();
    let vein = |offset: [f64; 3], speed: f64| insert("vein_target", offset, speed, 60.0);
    let steep = [-10.0, 0.0, 0.0];
    let flat = [0.0, 0.0, 0.0];
    let procedures: Vec<String> = vec![
        insert("artery_target", flat, 6.0, 80.0),
        insert("pleura_target", flat, 6.0, 90.0),
        format!("{}{}", missed_pass(4.0), vein(steep, 4.0)),
        insert("artery_target", flat, 6.0, 80.0),
        format!("{}{}", missed_pass(5.0), vein([-5.0, 0.0, 0.0], 5.0)),
        vein(steep, 5.0),
        insert("vein_target", [0.0, 0.0, 10.0], 6.0, 60.0),
        format!("{}{}", missed_pass(6.0), vein(flat, 6.0)),
        vein([-5.0, 0.0, 0.0], 6.0),
        vein(flat, 7.0),
        vein(flat, 7.0),
        vein([5.0, 0.0, 0.0], 8.0),
        vein(flat, 8.0),
        vein(flat, 9.0),
        vein([5.0, 0.0, 0.0], 9.0),
        vein(flat, 10.0),
        vein(flat, 10.0),
        vein([5.0, 0.0, 0.0], 11.0),
        vein(flat, 12.0),
        vein(flat, 12.0),
    ];
    for (i, text) in procedures.iter().enumerate() {
        let script = dir.path().join(format!("procedure-{:02}.toml", i + 1));
        std::fs::write(&script, text).unwrap();
        let mut c = command(
            &[
                "sim",
                "--headless",
                "--fast",
                "--script",
                script.to_str().unwrap(),
                "--trainee",
                "A. Trainee",
                "--db",
                "records.sqlite",
                "--json",
            ],
            None,
        );
        let r = json(&run(c.current_dir(dir.path()).stdout(Stdio::piped())));
        println!(
            "procedure {:2}: {} ({} passes, score {})",
            i + 1,
            r["outcome"],
            r["attempts"],
            r["score"]
        );
    }
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/records-report.html");
    let csv = dir.path().join("report.csv");
    let mut c = command(
        &[
            "records",
            "report",
            "--db",
            "records.sqlite",
            "--trainee",
            "A. Trainee",
            "--out",
            out.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ],
        None,
    );
    let r = run(c.current_dir(dir.path()));
    assert_eq!(r.code, 0, "{}", r.stderr);
    print!("{}", std::fs::read_to_string(&csv).unwrap());
    // The score and CUSUM plots on their own for the README (the page's third and fourth).
    let page = std::fs::read_to_string(&out).unwrap();
    let plots: Vec<&str> = page
        .split("<svg ")
        .skip(1)
        .map(|p| &p[..p.find("</svg>").unwrap() + 6])
        .collect();
    assert_eq!(plots.len(), 4);
    let docs = out.parent().unwrap();
    for (name, plot) in [
        ("records-score.svg", plots[2]),
        ("records-cusum.svg", plots[3]),
    ] {
        std::fs::write(docs.join(name), format!("<svg {plot}\n")).unwrap();
    }
}

#[test]
fn a_server_gone_by_the_end_is_one_line_after_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let Some(db) = fresh(Backend::Postgres, dir.path(), "gone") else {
        return;
    };
    let out = dir.path().join("run");
    let child = command(
        &[
            "sim",
            "--headless",
            "--script",
            &example("infraclavicular.toml"),
            "--trainee",
            "ned",
            "--db",
            &db,
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
        None,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    // The run checked the database before it started; it goes away while the run goes on
    // (a real-time run of about 9 s).
    common::wait_until_running(&out.join("session.jsonl"));
    let base = std::env::var("CLEM_TEST_PG").unwrap();
    let mut admin = postgres::Client::connect(&base, postgres::NoTls).unwrap();
    admin
        .batch_execute("DROP DATABASE clem_cli_gone WITH (FORCE)")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stdout}");
    // The result is shown, then why it was not recorded.
    let result: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(result["outcome"], "success");
    assert!(result.get("record").is_none());
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("clem: error"))
        .collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].contains("clem_cli_gone"), "{}", lines[0]);
    assert!(!stderr.contains("panicked"), "{stderr}");
}
