//! The report page, byte for byte: two reports (a short record, and one whose CUSUM crosses
//! each kind of limit) against the pages made for them before the page's generator was split
//! by section (`tests/data/report_*.html`, clem's version written as `@VERSION@`).
#![allow(clippy::unwrap_used)]

use clem_records::report::Crossing;
use clem_records::report::{CusumParams, Report};
use clem_records::report_html;
use clem_records::{Procedure, StoredProcedure};

/// `trainee`'s procedures with `outcomes` in order (ids from 1, a day apart, some with a
/// time to flashback, two needle passes for a failure).
fn procedures(trainee: &str, outcomes: &[&str]) -> Vec<StoredProcedure> {
    outcomes
        .iter()
        .enumerate()
        .map(|(i, outcome)| {
            let success = *outcome == "success";
            StoredProcedure {
                id: i as i64 + 1,
                procedure: Procedure {
                    trainee: trainee.to_owned(),
                    started_at: format!("2026-12-{:02}T09:00:00.000Z", i + 1),
                    scene: "builtin".to_owned(),
                    outcome: (*outcome).to_owned(),
                    complications: match *outcome {
                        "arterial_puncture" | "pneumothorax" => vec![(*outcome).to_owned()],
                        _ => Vec::new(),
                    },
                    attempts: if success { 1 } else { 2 },
                    redirections: (i % 3) as u32,
                    time_to_flashback_s: success.then_some(9.0 - 0.5 * i as f64),
                    max_depth_mm: 40.0,
                    score: if success { 70.0 + 2.5 * i as f64 } else { 0.0 },
                    ..Procedure::default()
                },
                log_bytes: None,
                log_path: None,
            }
        })
        .collect()
}

/// Asserts `report`'s page is `golden` (with this clem's version).
fn same_page(report: &Report, golden: &str) {
    let page = report_html(
        report,
        "lab/records <main>.sqlite",
        "2026-12-31T12:00:00.000Z",
    );
    let want = golden.replace("@VERSION@", env!("CARGO_PKG_VERSION"));
    if page != want {
        let line = page
            .lines()
            .zip(want.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(page.lines().count().min(want.lines().count()));
        panic!(
            "the page differs from the golden one at line {}:\n got: {:?}\nwant: {:?}",
            line + 1,
            page.lines().nth(line),
            want.lines().nth(line)
        );
    }
}

#[test]
fn a_short_record_page_is_unchanged() {
    let report = Report::new(
        "Ann <O'Neil> & co",
        procedures("Ann <O'Neil> & co", &["no_target", "success", "success"]),
        CusumParams::default(),
    )
    .unwrap();
    same_page(&report, include_str!("../data/report_short.html"));
}

#[test]
fn a_page_whose_cusum_crosses_each_kind_of_limit_is_unchanged() {
    // p0 = 20 %, p1 = 50 %, α = β = 0.2: h0 = h1 = 1, s = 0.339. Two failures cross h1 at
    // procedure 2, the successes bring it back below at 3 and below −h0 at 9.
    let params = CusumParams {
        acceptable: 0.2,
        unacceptable: 0.5,
        alpha: 0.2,
        beta: 0.2,
    };
    let mut outcomes = vec!["arterial_puncture", "pneumothorax"];
    outcomes.extend(["success"; 9]);
    outcomes.push("aborted");
    let report = Report::new("bo", procedures("bo", &outcomes), params).unwrap();
    assert_eq!(
        report.crossings,
        [
            Crossing::AboveH1(2),
            Crossing::BackBelowH1(3),
            Crossing::BelowMinusH0 { at: 9, k: 1 }
        ]
    );
    same_page(&report, include_str!("../data/report_crossings.html"));
}
