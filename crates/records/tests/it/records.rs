//! The records database on both backends: SQLite always, PostgreSQL when `CLEM_TEST_PG` names
//! a server (`.ci/run` starts one; otherwise those tests print that they skip).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_records::Cause;
use clem_records::report::CusumSignal;
use clem_records::report::{CusumParams, Report};
use clem_records::{Filter, Location, Procedure, Records, RecordsError, SessionLog};
use common::{fresh_pg, fresh_sqlite, procedure};

/// Runs `$body(&Location)` as one test on SQLite and one on PostgreSQL.
macro_rules! both_backends {
    ($name:ident, $body:ident) => {
        mod $name {
            #[test]
            fn sqlite() {
                let (_dir, location) = super::fresh_sqlite();
                super::$body(&location);
            }
            #[test]
            fn postgres() {
                if let Some(location) = super::fresh_pg(stringify!($name)) {
                    super::$body(&location);
                }
            }
        }
    };
}

both_backends!(two_trainees, two_trainees_listed_apart_and_in_order);
both_backends!(report_numbers, report_numbers_from_known_procedures);
both_backends!(log_round_trip, the_log_is_stored_compressed_and_read_back);
both_backends!(migrations, migrations_from_the_first_schema_version);
both_backends!(concurrent, two_writers_at_once_keep_all_their_rows);
both_backends!(newer_schema, a_newer_schema_is_refused_and_left_as_it_was);
both_backends!(every_column, every_column_reads_back_as_written);

fn two_trainees_listed_apart_and_in_order(location: &Location) {
    let mut r = Records::open(location).unwrap();
    // Recorded out of time order, interleaved.
    for (who, at, score) in [
        ("ann", "2026-12-03T10:00:00.000Z", 70.0),
        ("bob", "2026-12-01T09:00:00.000Z", 10.0),
        ("ann", "2026-12-01T10:00:00.000Z", 50.0),
        ("bob", "2026-12-02T09:00:00.000Z", 20.0),
        ("ann", "2026-12-02T10:00:00.000Z", 60.0),
    ] {
        r.record(&procedure(who, at, "success", score)).unwrap();
    }
    let ann = r.learning_curve("ann").unwrap();
    let scores: Vec<f64> = ann.iter().map(|p| p.procedure.score).collect();
    assert_eq!(scores, [50.0, 60.0, 70.0]);
    assert!(ann.iter().all(|p| p.procedure.trainee == "ann"));
    let bob = r.learning_curve("bob").unwrap();
    let scores: Vec<f64> = bob.iter().map(|p| p.procedure.score).collect();
    assert_eq!(scores, [10.0, 20.0]);
    let all = r.list(&Filter::default()).unwrap();
    let order: Vec<(&str, f64)> = all
        .iter()
        .map(|p| (p.procedure.trainee.as_str(), p.procedure.score))
        .collect();
    assert_eq!(
        order,
        [
            ("bob", 10.0),
            ("ann", 50.0),
            ("bob", 20.0),
            ("ann", 60.0),
            ("ann", 70.0)
        ]
    );
    let since = r
        .list(&Filter {
            trainee: Some("ann".to_owned()),
            since: Some(clem_records::parse_since("2026-12-02").unwrap()),
        })
        .unwrap();
    assert_eq!(since.len(), 2);
    assert_eq!(
        r.trainees().unwrap(),
        [("ann".to_owned(), 3), ("bob".to_owned(), 2)]
    );
    assert!(r.learning_curve("nobody").unwrap().is_empty());
}

fn report_numbers_from_known_procedures(location: &Location) {
    let mut r = Records::open(location).unwrap();
    // Failure, success, success, failure, success, then five successes.
    let outcomes = [
        ("arterial_puncture", 0.0, None, 2),
        ("success", 70.0, Some(8.0), 2),
        ("success", 85.0, Some(6.0), 1),
        ("pneumothorax", 0.0, None, 1),
        ("success", 90.0, Some(4.0), 1),
        ("success", 95.0, Some(3.0), 1),
        ("success", 100.0, Some(3.0), 1),
        ("success", 100.0, Some(2.0), 1),
        ("success", 100.0, Some(2.5), 1),
        ("success", 100.0, Some(2.5), 1),
    ];
    for (i, (outcome, score, ttf, attempts)) in outcomes.into_iter().enumerate() {
        let mut p = procedure(
            "cy",
            &format!("2026-12-{:02}T08:00:00.000Z", i + 1),
            outcome,
            score,
        );
        p.time_to_flashback_s = ttf;
        p.attempts = attempts;
        r.record(&p).unwrap();
    }
    let report = Report::new(
        "cy",
        r.learning_curve("cy").unwrap(),
        CusumParams::default(),
    )
    .unwrap();
    // By hand: s = ln(0.9/0.8) / (ln 2 + ln(0.9/0.8)) = 0.117783 / 0.810930 = 0.145245.
    let s = 0.145_245;
    let hand = [
        1.0 - s,
        1.0 - 2.0 * s,
        1.0 - 3.0 * s,
        2.0 - 4.0 * s,
        2.0 - 5.0 * s,
        2.0 - 6.0 * s,
        2.0 - 7.0 * s,
        2.0 - 8.0 * s,
        2.0 - 9.0 * s,
        2.0 - 10.0 * s,
    ];
    assert_eq!(report.cusum.len(), 10);
    for (i, (got, want)) in report.cusum.iter().zip(hand).enumerate() {
        assert!(
            (got - want).abs() < 1e-5,
            "procedure {}: {got} vs {want}",
            i + 1
        );
    }
    // 0.547550 after ten: above −h0 = −2.7095, below h1: no decision yet.
    assert_eq!(report.signal, None);
    assert!((report.cusum[9] - 0.547_55).abs() < 1e-4);
    // Rates and means by hand.
    let f = &report.first_five;
    assert_eq!(f.n, 5);
    assert!((f.success_rate - 0.6).abs() < 1e-12);
    assert!((f.arterial_rate - 0.2).abs() < 1e-12);
    assert!((f.pneumothorax_rate - 0.2).abs() < 1e-12);
    assert!((f.complication_rate - 0.4).abs() < 1e-12);
    assert!((f.score - 49.0).abs() < 1e-9); // (0 + 70 + 85 + 0 + 90) / 5
    assert!((f.attempts - 1.4).abs() < 1e-12);
    assert!((f.time_to_flashback_s.unwrap() - 6.0).abs() < 1e-12); // (8 + 6 + 4) / 3
    let l = &report.last_five;
    assert!((l.score - 99.0).abs() < 1e-9);
    assert!((l.time_to_flashback_s.unwrap() - 2.6).abs() < 1e-12);
    assert_eq!(l.complication_rate, 0.0);
    assert!((report.overall.success_rate - 0.8).abs() < 1e-12);
    // The CSV a user gets: its cusum column by hand.
    let csv = report.csv();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 11);
    assert!(lines[1].starts_with("1,"), "{}", lines[1]);
    assert!(
        lines[1].ends_with(",arterial_puncture,arterial_puncture,2,0,,0,1,0.8548"),
        "{}",
        lines[1]
    );
    assert!(
        lines[4].ends_with(",pneumothorax,1,0,,0,1,1.4190"),
        "{}",
        lines[4]
    );
    assert!(lines[10].ends_with(",2.500,100,0,0.5476"), "{}", lines[10]);
    // Ten more failures: the curve crosses h1 at the thirteenth procedure: 0.547550 + k (1 − s) >= 2.709510
    // first for k = 3 (0.5476 + 3 × 0.854755 = 3.1118).
    for i in 0..10 {
        r.record(&procedure(
            "cy",
            &format!("2026-12-{:02}T08:00:00.000Z", i + 11),
            "no_target",
            0.0,
        ))
        .unwrap();
    }
    let report = Report::new(
        "cy",
        r.learning_curve("cy").unwrap(),
        CusumParams::default(),
    )
    .unwrap();
    assert_eq!(report.signal, Some(CusumSignal::Unacceptable(13)));
}

fn the_log_is_stored_compressed_and_read_back(location: &Location) {
    let mut r = Records::open(location).unwrap();
    let mut text = String::from(
        "{\"kind\":\"header\",\"version\":1,\"scene\":\"builtin\",\"config\":\"x\"}\n",
    );
    for n in 1..=5000 {
        text.push_str(&format!(
            "{{\"kind\":\"tick\",\"n\":{n},\"dt\":0.001,\"p\":[{}.5,-10.25,3.0]}}\n",
            n % 97
        ));
    }
    let mut p = procedure("dee", "2026-12-05T08:00:00.000Z", "success", 100.0);
    p.log = Some(SessionLog {
        path: Some("run/session.jsonl".to_owned()),
        jsonl: text.clone().into_bytes(),
    });
    let with_log = r.record(&p).unwrap();
    let without = r
        .record(&procedure(
            "dee",
            "2026-12-06T08:00:00.000Z",
            "success",
            100.0,
        ))
        .unwrap();
    let log = r.log(with_log).unwrap().unwrap();
    assert_eq!(log.jsonl, text.as_bytes());
    assert_eq!(log.path.as_deref(), Some("run/session.jsonl"));
    assert!(r.log(without).unwrap().is_none());
    assert!(r.log(9999).unwrap().is_none());
    let stored = r.get(with_log).unwrap().unwrap();
    let bytes = stored.log_bytes.unwrap();
    assert!(
        bytes > 0 && bytes * 5 < text.len() as u64,
        "{bytes} of {}",
        text.len()
    );
    let json = stored.to_json();
    assert_eq!(json["log"]["stored_bytes"], bytes);
    assert_eq!(json["trainee"], "dee");
    assert!(r.get(9999).unwrap().is_none());
}

fn every_column_reads_back_as_written(location: &Location) {
    let mut r = Records::open(location).unwrap();
    // Every value distinct, so that two columns swapped in the row mapping show.
    let p = Procedure {
        trainee: "lou".to_owned(),
        started_at: "2026-12-11T08:00:00.000Z".to_owned(),
        scene: "patients/p7".to_owned(),
        patient: Some("seed 7".to_owned()),
        device: Some("udp:127.0.0.1:9000".to_owned()),
        device_model: Some("touch".to_owned()),
        params: Some("shipped: skin, fat".to_owned()),
        outcome: "pneumothorax".to_owned(),
        complications: vec!["arterial_puncture".to_owned(), "pneumothorax".to_owned()],
        attempts: 3,
        redirections: 2,
        time_to_flashback_s: Some(7.25),
        angle_to_skin_deg: Some(31.5),
        angle_to_notch_deg: Some(12.75),
        max_depth_mm: 44.5,
        bone_contacts: Some(4),
        duration_s: Some(61.0),
        closest_artery_mm: Some(1.5),
        closest_pleura_mm: Some(0.25),
        score: 15.0,
        log: Some(SessionLog {
            path: Some("runs/7/session.jsonl".to_owned()),
            jsonl: b"{\"kind\":\"header\"}\n".to_vec(),
        }),
    };
    let id = r.record(&p).unwrap();
    let back = r.get(id).unwrap().unwrap();
    assert_eq!(
        back.procedure,
        Procedure {
            log: None,
            ..p.clone()
        }
    );
    assert_eq!(back.log_path.as_deref(), Some("runs/7/session.jsonl"));
    assert!(back.log_bytes.is_some_and(|b| b > 0), "{back:?}");
    assert_eq!(r.list(&Filter::trainee("lou")).unwrap(), [back]);
    assert_eq!(r.log(id).unwrap(), p.log);
}

#[test]
fn a_folder_that_cannot_be_made_or_a_folder_as_the_file_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "not a folder\n").unwrap();
    let under_a_file = Location::Sqlite(file.join("clem").join("records.sqlite"));
    let err = Records::open(&under_a_file).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(&err, RecordsError::Folder { folder, .. } if *folder == file.join("clem")),
        "{message}"
    );
    // The file system's error is kept as the source, and its text is in the one line.
    let source = std::error::Error::source(&err).unwrap();
    assert!(
        source.downcast_ref::<std::io::Error>().is_some(),
        "{source:?}"
    );
    assert!(message.contains(&source.to_string()), "{message}");
    assert!(message.contains(&under_a_file.display()) && !message.contains('\n'));
    let err = Records::open(&Location::Sqlite(dir.path().to_path_buf())).unwrap_err();
    assert!(matches!(err, RecordsError::Unusable { .. }), "{err}");
    assert!(err.to_string().contains("a folder"), "{err}");
}

#[test]
fn an_unreadable_stored_log_is_one_line_naming_the_procedure() {
    let (_dir, location) = fresh_sqlite();
    let mut r = Records::open(&location).unwrap();
    let id = r
        .record(&procedure(
            "mo",
            "2026-12-12T08:00:00.000Z",
            "success",
            90.0,
        ))
        .unwrap();
    let c = rusqlite::Connection::open(location.path().unwrap()).unwrap();
    c.execute(
        "UPDATE procedures SET log_gz = x'1f8b00ff' WHERE id = ?1",
        [id],
    )
    .unwrap();
    let err = r.log(id).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(&err, RecordsError::Log { id: at, .. } if *at == id),
        "{message}"
    );
    assert!(message.contains(&format!("procedure {id}")), "{message}");
    let source = std::error::Error::source(&err).unwrap();
    assert!(
        source.downcast_ref::<std::io::Error>().is_some(),
        "{source:?}"
    );
    // The row itself still reads.
    assert_eq!(r.get(id).unwrap().unwrap().log_bytes, Some(4));
}

/// The first schema's table, written without clem-records' newer columns, as a clem of
/// schema version 1 wrote it.
fn insert_v1_row(location: &Location) {
    let sql = "INSERT INTO procedures (trainee, started_at, scene, outcome, complications, \
               attempts, redirections, time_to_flashback_s, max_depth_mm, score, log_path) \
               VALUES ('eve', '2026-11-30T08:00:00.000Z', 'builtin', 'arterial_puncture', \
               'arterial_puncture', 2, 1, NULL, 38.5, 0, 'old/session.jsonl')";
    match location {
        Location::Sqlite(path) => {
            let c = rusqlite::Connection::open(path).unwrap();
            c.execute_batch(sql).unwrap();
        }
        Location::Postgres(url) => {
            let mut c = postgres::Client::connect(url, postgres::NoTls).unwrap();
            c.batch_execute(sql).unwrap();
        }
    }
}

fn migrations_from_the_first_schema_version(location: &Location) {
    {
        let mut v1 = Records::open_at_version(location, 1).unwrap();
        assert_eq!(v1.schema_version().unwrap(), 1);
        // A version-1 database lacks the newer columns: a full record cannot be written, and
        // the backend's error comes with it.
        let err = v1
            .record(&procedure(
                "eve",
                "2026-12-01T08:00:00.000Z",
                "success",
                100.0,
            ))
            .unwrap_err();
        let message = err.to_string();
        assert!(
            matches!(
                (&err, location),
                (
                    RecordsError::Write {
                        source: Cause::Sqlite(_),
                        ..
                    },
                    Location::Sqlite(_)
                ) | (
                    RecordsError::Write {
                        source: Cause::Postgres(_),
                        ..
                    },
                    Location::Postgres(_)
                )
            ),
            "{message}"
        );
        assert!(message.contains("patient"), "{message}");
    }
    insert_v1_row(location);
    let mut r = Records::open(location).unwrap();
    assert_eq!(r.schema_version().unwrap(), clem_records::LATEST_VERSION);
    let mut p = procedure("eve", "2026-12-01T08:00:00.000Z", "success", 100.0);
    p.angle_to_skin_deg = Some(20.0);
    p.device_model = Some("touch".to_owned());
    r.record(&p).unwrap();
    let eve = r.learning_curve("eve").unwrap();
    assert_eq!(eve.len(), 2);
    let old = &eve[0].procedure;
    assert_eq!(old.outcome, "arterial_puncture");
    assert_eq!(old.complications, ["arterial_puncture"]);
    assert_eq!((old.attempts, old.redirections), (2, 1));
    assert_eq!(old.max_depth_mm, 38.5);
    assert_eq!(old.angle_to_skin_deg, None);
    assert_eq!(old.device_model, None);
    assert_eq!(eve[0].log_path.as_deref(), Some("old/session.jsonl"));
    assert_eq!(eve[0].log_bytes, None);
    assert_eq!(eve[1].procedure.angle_to_skin_deg, Some(20.0));
    assert_eq!(eve[1].procedure.device_model.as_deref(), Some("touch"));
    drop(r);
    // Opening again migrates nothing more.
    let mut again = Records::open(location).unwrap();
    assert_eq!(
        again.schema_version().unwrap(),
        clem_records::LATEST_VERSION
    );
    assert_eq!(again.list(&Filter::default()).unwrap().len(), 2);
}

fn two_writers_at_once_keep_all_their_rows(location: &Location) {
    // The schema exists before the writers start, as with two trainers at one database.
    drop(Records::open(location).unwrap());
    let writers: Vec<_> = ["fay", "gus"]
        .into_iter()
        .map(|who| {
            let location = location.clone();
            std::thread::spawn(move || {
                let mut r = Records::open(&location).unwrap();
                for i in 0..25 {
                    r.record(&procedure(
                        who,
                        &format!("2026-12-07T08:{i:02}:00.000Z"),
                        "success",
                        80.0,
                    ))
                    .unwrap();
                }
            })
        })
        .collect();
    for w in writers {
        w.join().unwrap();
    }
    let mut r = Records::open(location).unwrap();
    let all = r.list(&Filter::default()).unwrap();
    assert_eq!(all.len(), 50);
    let mut ids: Vec<i64> = all.iter().map(|p| p.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 50);
    assert_eq!(r.learning_curve("fay").unwrap().len(), 25);
    assert_eq!(r.learning_curve("gus").unwrap().len(), 25);
}

fn a_newer_schema_is_refused_and_left_as_it_was(location: &Location) {
    {
        let mut r = Records::open(location).unwrap();
        r.record(&procedure(
            "hal",
            "2026-12-08T08:00:00.000Z",
            "success",
            90.0,
        ))
        .unwrap();
    }
    // A later clem's migration 3.
    match location {
        Location::Sqlite(path) => {
            let c = rusqlite::Connection::open(path).unwrap();
            c.execute_batch(
                "INSERT INTO clem_schema VALUES (3, 'later'); PRAGMA user_version = 3;",
            )
            .unwrap();
        }
        Location::Postgres(url) => {
            let mut c = postgres::Client::connect(url, postgres::NoTls).unwrap();
            c.batch_execute("INSERT INTO clem_schema VALUES (3, 'later')")
                .unwrap();
        }
    }
    let before = snapshot(location);
    let err = Records::open(location).unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(
            err,
            RecordsError::NewerSchema {
                found: 3,
                known: 2,
                ..
            }
        ),
        "{message}"
    );
    assert!(
        message.contains("newer clem") && !message.contains('\n'),
        "{message}"
    );
    assert!(message.contains(&location.display()), "{message}");
    assert_eq!(snapshot(location), before, "the database changed");
}

/// What a database holds: the file's bytes, or the server's rows as text.
fn snapshot(location: &Location) -> Vec<u8> {
    match location {
        Location::Sqlite(path) => std::fs::read(path).unwrap(),
        Location::Postgres(url) => {
            let mut c = postgres::Client::connect(url, postgres::NoTls).unwrap();
            let mut out = String::new();
            for r in c
                .query(
                    "SELECT version, applied_at FROM clem_schema ORDER BY version",
                    &[],
                )
                .unwrap()
            {
                out.push_str(&format!(
                    "{}:{};",
                    r.get::<_, i64>(0),
                    r.get::<_, String>(1)
                ));
            }
            for r in c
                .query("SELECT id, trainee, score FROM procedures ORDER BY id", &[])
                .unwrap()
            {
                out.push_str(&format!(
                    "{}:{}:{};",
                    r.get::<_, i64>(0),
                    r.get::<_, String>(1),
                    r.get::<_, f64>(2)
                ));
            }
            out.into_bytes()
        }
    }
}

/// Asserts `path` is refused with one line naming it and `needle`, its bytes unchanged.
fn refused_unchanged(path: &std::path::Path, needle: &str) -> RecordsError {
    let before = std::fs::read(path).unwrap();
    let err = Records::open(&Location::Sqlite(path.to_path_buf())).unwrap_err();
    let message = err.to_string();
    assert!(message.contains(needle), "{message}");
    assert!(message.contains(&path.display().to_string()), "{message}");
    assert!(!message.contains('\n'), "{message}");
    assert_eq!(
        std::fs::read(path).unwrap(),
        before,
        "{} changed",
        path.display()
    );
    for side in ["-wal", "-journal"] {
        let mut name = path.as_os_str().to_owned();
        name.push(side);
        let side_file = std::path::PathBuf::from(name);
        assert!(
            !side_file.exists() || std::fs::metadata(&side_file).unwrap().len() == 0,
            "{} was written",
            side_file.display()
        );
    }
    err
}

#[test]
fn a_file_that_is_not_a_database_is_refused_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.txt");
    std::fs::write(&path, "procedures: ann 3, bob 2\n".repeat(200)).unwrap();
    let err = refused_unchanged(&path, "not a SQLite database");
    assert!(matches!(err, RecordsError::NotClem { .. }));
}

#[test]
fn another_applications_sqlite_file_is_refused_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("other.sqlite");
    {
        let c = rusqlite::Connection::open(&path).unwrap();
        c.execute_batch("CREATE TABLE contacts (name TEXT); INSERT INTO contacts VALUES ('x');")
            .unwrap();
    }
    let err = refused_unchanged(&path, "another application");
    assert!(matches!(err, RecordsError::NotClem { .. }));
}

#[test]
fn a_damaged_clem_file_is_refused_unchanged() {
    let (dir, location) = fresh_sqlite();
    {
        let mut r = Records::open(&location).unwrap();
        for i in 0..30 {
            let mut p = procedure(
                "ida",
                &format!("2026-12-09T08:{i:02}:00.000Z"),
                "success",
                90.0,
            );
            p.log = Some(SessionLog {
                path: None,
                // Incompressible enough to fill overflow pages.
                jsonl: (0..20_000u32)
                    .map(|k| (k.wrapping_mul(2_654_435_761) >> 13) as u8)
                    .collect(),
            });
            r.record(&p).unwrap();
        }
    }
    let path = location.path().unwrap().to_path_buf();
    let mut bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() > 8 * 4096, "{} bytes", bytes.len());
    // Pages 2 to 5 (the schema table's and the procedures' b-tree roots) overwritten.
    for b in &mut bytes[4096..5 * 4096] {
        *b = 0x5A;
    }
    std::fs::write(&path, &bytes).unwrap();
    let err = refused_unchanged(&path, "damaged");
    assert!(matches!(err, RecordsError::Damaged { .. }), "{err}");
    // A truncated header is refused too.
    let torn = dir.path().join("torn.sqlite");
    std::fs::write(&torn, &bytes[..60]).unwrap();
    refused_unchanged(&torn, "left untouched");
}

#[test]
fn an_empty_file_becomes_a_clem_database() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("new").join("records.sqlite");
    let location = Location::Sqlite(path.clone());
    let mut r = Records::open(&location).unwrap();
    r.record(&procedure(
        "jo",
        "2026-12-10T08:00:00.000Z",
        "success",
        100.0,
    ))
    .unwrap();
    drop(r);
    let header = std::fs::read(&path).unwrap();
    assert_eq!(&header[..16], b"SQLite format 3\0");
    // application_id "Clem" at offset 68, user_version 2 at offset 60.
    assert_eq!(&header[68..72], b"Clem");
    assert_eq!(&header[60..64], &[0, 0, 0, 2]);
    // And an existing empty file.
    let empty = dir.path().join("empty.sqlite");
    std::fs::write(&empty, b"").unwrap();
    let mut r = Records::open(&Location::Sqlite(empty)).unwrap();
    assert_eq!(r.schema_version().unwrap(), 2);
}

#[test]
fn a_foreign_procedures_table_on_the_server_is_refused_unchanged() {
    let Some(location) = fresh_pg("foreign") else {
        return;
    };
    let Location::Postgres(url) = &location else {
        unreachable!()
    };
    let mut c = postgres::Client::connect(url, postgres::NoTls).unwrap();
    c.batch_execute(
        "CREATE TABLE procedures (code TEXT); INSERT INTO procedures VALUES ('appendectomy');",
    )
    .unwrap();
    let err = Records::open(&location).unwrap_err();
    assert!(matches!(err, RecordsError::NotClem { .. }), "{err}");
    let rows: Vec<String> = c
        .query("SELECT code FROM procedures", &[])
        .unwrap()
        .iter()
        .map(|r| r.get(0))
        .collect();
    assert_eq!(rows, ["appendectomy"]);
    let schema: i64 = c
        .query_one(
            "SELECT COUNT(*) FROM information_schema.tables WHERE table_name = 'clem_schema'",
            &[],
        )
        .unwrap()
        .get(0);
    assert_eq!(schema, 0, "the refusal created clem's table");
}

#[test]
fn an_unreachable_server_is_one_line_without_the_password() {
    let err = Records::open(&Location::Postgres(
        "postgres://clem:hunter2@127.0.0.1:1/none?connect_timeout=5".to_owned(),
    ))
    .unwrap_err();
    let message = err.to_string();
    assert!(matches!(err, RecordsError::Open { .. }), "{message}");
    assert!(
        !message.contains("hunter2") && !message.contains('\n'),
        "{message}"
    );
    assert!(message.contains("127.0.0.1:1"), "{message}");
    // The client's error is the source; the message carries its text.
    let source = std::error::Error::source(&err).unwrap();
    assert!(
        matches!(source.downcast_ref::<Cause>(), Some(Cause::Postgres(_))),
        "{source:?}"
    );
    assert!(message.ends_with(&source.to_string()), "{message}");
}

#[test]
fn a_procedure_from_a_run_summary_keeps_its_numbers() {
    let (_dir, location) = fresh_sqlite();
    let summary = serde_json::json!({
        "outcome": "success", "attempts": 2, "redirections": 1, "complications": [],
        "max_depth_mm": 35.25, "time_to_flashback_s": 4.5, "angle_to_skin_deg": 22.0,
        "angle_to_notch_deg": 18.0, "bone_contacts": 1, "time_s": 12.0, "score": 80.0
    });
    let p = Procedure {
        trainee: "kim".to_owned(),
        started_at: clem_records::now_utc(),
        scene: "builtin".to_owned(),
        ..Procedure::from_summary(&summary)
    };
    let mut r = Records::open(&location).unwrap();
    let id = r.record(&p).unwrap();
    let back = r.get(id).unwrap().unwrap().procedure;
    assert_eq!(back, p);
    assert_eq!(back.time_to_flashback_s, Some(4.5));
    assert_eq!(back.bone_contacts, Some(1));
}
