//! Arguments as people type them (issue 16, item 1): coordinates with a leading minus, the
//! Unicode minus of a pasted value, "required" errors that name every alternative, help text
//! that pastes back.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json};

/// Every command, as `clem --help` lists them.
const COMMANDS: [&str; 9] = [
    "profile", "lem", "deform", "fit", "mesh", "bench", "phantom", "sim", "render",
];

#[test]
fn a_coordinate_with_a_leading_minus_is_a_value_not_a_flag() {
    // The command: the point is far from the built-in phantom's skin, and that is
    // what clem now says (it used to read `-6` as a flag).
    let line = fails(
        &[
            "render",
            "--contact",
            "-60,-130,60",
            "--depth",
            "10",
            "--out",
            "/tmp/unused.png",
        ],
        &["--contact", "no skin within 100 mm"],
    );
    assert!(!line.contains("unexpected argument"), "{line}");
    // Every X,Y,Z option takes the plain form: a failure later than parsing proves it.
    for args in [
        &[
            "deform",
            "--mesh",
            "/nonexistent/a.obj",
            "--contact",
            "-1,-2,-3",
            "--tool",
            "-1,-2,-4",
            "--model",
            "clem",
            "--alpha",
            "-0.001",
            "--c1",
            "0.25",
            "--c2",
            "0",
            "--out",
            "/tmp/unused.obj",
        ][..],
        &[
            "fit",
            "--rest",
            "/nonexistent/r.obj",
            "--pressed",
            "/nonexistent/p.obj",
            "--contact",
            "-1,-2,-3",
            "--direction",
            "-1,0,0",
        ],
        &[
            "mesh",
            "--ct",
            "/nonexistent/ct.nii",
            "--scene",
            "/tmp/unused-scene",
            "--landmark",
            "insertion_site=-60,-80,40",
            "--iso",
            "-300",
        ],
    ] {
        let line = fails(args, &["/nonexistent/"]);
        assert!(!line.contains("unexpected argument"), "{line}");
    }
}

#[test]
fn the_unicode_minus_reads_as_a_minus() {
    let ascii = clem(&[
        "profile", "--model", "clem", "--alpha", "-0.0005", "--c1", "0.25", "--c2", "-0.5",
        "--step", "1", "--json",
    ]);
    let unicode = clem(&[
        "profile",
        "--model",
        "clem",
        "--alpha",
        "\u{2212}0.0005",
        "--c1",
        "0.25",
        "--c2",
        "\u{2212}0.5",
        "--step",
        "1",
        "--json",
    ]);
    let (a, u) = (json(&ascii), json(&unicode));
    assert_eq!(a, u);
    // w(0) = exp(C2) = exp(-0.5): the sign was read.
    assert!((a["weight"][0].as_f64().unwrap() - (-0.5f64).exp()).abs() < 1e-12);
    // In a coordinate too: the same refusal as with ASCII minus, past parsing.
    fails(
        &[
            "render",
            "--contact",
            "\u{2212}60,\u{2212}130,60",
            "--depth",
            "10",
            "--out",
            "/tmp/unused.png",
        ],
        &["no skin within 100 mm"],
    );
}

#[test]
fn help_text_has_only_ascii_minus_signs() {
    for command in COMMANDS {
        let r = clem(&[command, "--help"]);
        assert_eq!(r.code, 0);
        assert!(
            !r.stdout.contains('\u{2212}'),
            "clem {command} --help has a Unicode minus: {}",
            r.stdout
        );
    }
    let top = clem(&["--help"]);
    assert!(!top.stdout.contains('\u{2212}'), "{}", top.stdout);
    // The mesh help's iso example pastes back as a number.
    let mesh = clem(&["mesh", "--help"]).stdout;
    assert!(mesh.contains("-300 for the skin"), "{mesh}");
}

#[test]
fn required_errors_name_every_alternative() {
    fails(&["fit"], &["--profile", "or --rest"]);
    fails(&["profile"], &["--model", "or --params"]);
    fails(
        &[
            "deform",
            "--mesh",
            "a.obj",
            "--contact",
            "0,0,0",
            "--tool",
            "0,0,1",
            "--out",
            "b.obj",
        ],
        &["--model", "or --params"],
    );
    fails(&["phantom"], &["--out", "or --scene"]);
    fails(&["mesh", "--ct", "ct.nii"], &["--out", "or --scene"]);
    // Either alternative satisfies it: a profile from the shipped parameter file.
    let r = clem(&[
        "profile",
        "--params",
        "../../params/default.toml",
        "--set",
        "needle",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.starts_with("r_mm,weight\n"));
}

#[test]
fn the_bench_data_folder_is_found_at_run_time_and_a_missing_one_named() {
    // Refused before any benchmark runs: one line naming the folder.
    fails(
        &["bench", "--quick", "--data", "/nonexistent/shared-data"],
        &["--data", "/nonexistent/shared-data", "not a folder"],
    );
}
