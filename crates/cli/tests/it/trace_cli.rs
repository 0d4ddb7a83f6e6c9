//! `clem sim --headless --trace FILE.csv [--plot FILE.png]` (issue 11, item 5): the force trace
//! of a scripted run and of a run a UDP driver moves, read back as the user gets it; the plot
//! drawn from it; the refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_haptics::Capabilities;
use clem_haptics::udp::{PosePacket, encode_pose_packet};
use common::{clem, example, fails, json};
use glam::{DQuat, DVec3};
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const HEADER: &str = "time_s,tool,depth_mm,force_n,rendered_force_n,tissue,event";

/// One trace row as text columns.
struct Row {
    time_s: f64,
    tool: String,
    depth_mm: f64,
    force_n: f64,
    rendered_force_n: f64,
    tissue: String,
    events: Vec<String>,
}

/// Reads a trace with a plain CSV split (not clem's reader): the header, then the rows.
fn read(path: &Path) -> (String, Vec<Row>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_owned();
    let rows = lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), 7, "{l}");
            Row {
                time_s: c[0].parse().unwrap(),
                tool: c[1].to_owned(),
                depth_mm: c[2].parse().unwrap(),
                force_n: c[3].parse().unwrap(),
                rendered_force_n: c[4].parse().unwrap(),
                tissue: c[5].to_owned(),
                events: c[6]
                    .split(';')
                    .filter(|e| !e.is_empty())
                    .map(str::to_owned)
                    .collect(),
            }
        })
        .collect();
    (header, rows)
}

/// Time strictly increases, by about 1 ms a row.
fn assert_one_row_per_tick(rows: &[Row]) {
    let mut dts: Vec<f64> = rows.windows(2).map(|w| w[1].time_s - w[0].time_s).collect();
    assert!(
        dts.iter().all(|&dt| dt > 0.0),
        "time goes back or stands still"
    );
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let mean = (rows.last().unwrap().time_s - rows[0].time_s) / (rows.len() - 1) as f64;
    assert!((median - 1e-3).abs() < 5e-5, "median step {median} s");
    assert!((mean - 1e-3).abs() < 5e-5, "mean step {mean} s");
}

/// The index of the first row carrying `event`.
fn first(rows: &[Row], event: &str) -> Option<usize> {
    rows.iter()
        .position(|r| r.events.iter().any(|e| e == event))
}

#[test]
fn a_scripted_run_writes_one_row_per_tick_and_a_plot_of_it() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("vein.csv");
    let plot = dir.path().join("vein.png");
    let r = clem(&[
        "sim",
        "--headless",
        "--script",
        &example("infraclavicular.toml"),
        "--trace",
        trace.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
        "--json",
    ]);
    let j = json(&r);
    let (header, rows) = read(&trace);
    assert_eq!(header, HEADER);
    let ticks = j["servo"]["ticks"].as_u64().unwrap();
    assert_eq!(j["trace"]["rows"].as_u64().unwrap(), rows.len() as u64);
    assert_eq!(j["trace"]["missing_facts"], 0);
    // Every tick the servo ran is a row, but those after the frame loop's last read.
    let n = rows.len() as u64;
    assert!(n <= ticks && ticks - n <= 5, "{n} rows, {ticks} ticks");
    assert_one_row_per_tick(&rows);

    // The script palpates, then inserts towards the vein: the finger's rows, then the needle's
    // touching the skin, puncturing it and reaching the vein, in that order.
    // (examples/infraclavicular.toml presses the clavicle point just past the bone, 4.6 mm down.)
    assert!(rows.iter().any(|r| r.tool == "finger" && r.depth_mm > 4.0));
    let contact = first(&rows, "skin_contact").expect("skin_contact");
    let skin = first(&rows, "puncture:skin").expect("puncture:skin");
    let vein = first(&rows, "puncture:vein").expect("puncture:vein");
    let flashback = first(&rows, "flashback").expect("flashback");
    assert!(
        contact < skin && skin < flashback,
        "{contact} {skin} {flashback}"
    );
    assert_eq!(vein, flashback, "the vein's pop is the flashback's tick");
    assert_eq!(rows[vein].events, ["puncture:vein", "flashback"]);
    assert_eq!(rows[vein].tissue, "vein");
    assert!(rows[contact..].iter().all(|r| r.tool == "needle"));
    // The skin gives way at its puncture force (2 N in the shipped tissue table), along the
    // needle: the force at the pop, then a drop of more than half.
    let pop = rows[skin].force_n;
    assert!((1.0..=3.0).contains(&pop), "skin puncture at {pop} N");
    assert!(
        rows[skin + 1].force_n < 0.5 * pop,
        "{}",
        rows[skin + 1].force_n
    );
    // Depth past the skin grows along the insertion to the vein (≈ 30-45 mm on the phantom).
    assert!(
        (25.0..50.0).contains(&rows[vein].depth_mm),
        "{}",
        rows[vein].depth_mm
    );

    // The device never renders more than its clamp (the Touch's peak force, the virtual
    // device's default); the tissue may ask for more, e.g. the finger pressed 16 mm.
    let clamp = Capabilities::geomagic_touch().max_force_n;
    let rendered_max = rows
        .iter()
        .map(|r| r.rendered_force_n.abs())
        .fold(0.0, f64::max);
    let tissue_max = rows.iter().map(|r| r.force_n).fold(0.0, f64::max);
    eprintln!("largest rendered {rendered_max:.3} N, largest tissue force {tissue_max:.3} N");
    assert!(rendered_max <= clamp + 1e-5, "{rendered_max} N");
    assert!(
        rendered_max > 0.5 * clamp,
        "the device was pushed: {rendered_max} N"
    );
    if j["servo"]["clamped_ticks"].as_u64().unwrap() > 0 {
        assert!(
            tissue_max > clamp,
            "the clamp acted, so the tissue asked for more"
        );
    }

    // The plot: a PNG that is not blank.
    let img = image::open(&plot).unwrap().to_luma8();
    assert!(img.width() >= 800 && img.height() >= 600);
    let px: Vec<f64> = img.pixels().map(|p| f64::from(p.0[0])).collect();
    let mean = px.iter().sum::<f64>() / px.len() as f64;
    let var = px.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / px.len() as f64;
    assert!(var > 100.0, "pixel variance {var}");
    // Coloured curves, not only black text on white.
    let rgb = image::open(&plot).unwrap().to_rgb8();
    let coloured = rgb
        .pixels()
        .filter(|p| {
            let [r, g, b] = p.0.map(i32::from);
            (r - g).abs().max((g - b).abs()).max((r - b).abs()) > 60
        })
        .count();
    assert!(coloured > 2000, "{coloured} coloured pixels");
}

#[test]
fn bad_trace_and_plot_options_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let script = example("infraclavicular.toml");
    let trace = dir.path().join("t.csv");
    let t = trace.to_str().unwrap();
    fails(
        &["sim", "--headless", "--script", &script, "--plot", "p.png"],
        &["--trace"],
    );
    fails(&["sim", "--trace", t], &["--headless"]);
    let txt = dir.path().join("p.txt");
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            &script,
            "--trace",
            t,
            "--plot",
            txt.to_str().unwrap(),
        ],
        &["p.txt", ".png"],
    );
    assert!(!trace.exists(), "a refused plot is refused before the run");
    let nowhere = dir.path().join("missing/t.csv");
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            &script,
            "--trace",
            nowhere.to_str().unwrap(),
        ],
        &["missing/t.csv"],
    );
}

fn pose(sequence: u64, position_mm: DVec3) -> [u8; 112] {
    encode_pose_packet(&PosePacket {
        sequence,
        driver_time_ns: sequence.wrapping_mul(1_000_000),
        position_mm,
        orientation: DQuat::IDENTITY,
        velocity_mm_s: None,
        buttons: 0,
    })
}

#[test]
fn a_run_a_driver_moves_writes_its_trace_through_the_silence() {
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let address = format!("127.0.0.1:{port}");
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("driven.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args([
            "sim",
            "--headless",
            "--device",
            &format!("udp:{address}"),
            "--duration-s",
            "2.5",
            "--trace",
            trace.to_str().unwrap(),
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    assert!(line.contains("listening for a driver"), "{line}");
    let driver = UdpSocket::bind("127.0.0.1:0").unwrap();
    driver.connect(&address).unwrap();
    driver.set_nonblocking(true).unwrap();
    // From 5 mm in front of the skin (device z = −35 mm; the skin is at −40 mm) the stylus
    // presses in at 6 mm/s for 1 s (to 1 mm into the skin, short of its puncture), about one
    // pose per ms once clem answers; 1.5 s after that answer (by the clock, not by the count
    // of poses, which a loaded machine stretches) the driver falls silent, well before the
    // 2.5 s run ends.
    let start = Instant::now();
    let mut seq = 0u64;
    let mut answered_at: Option<Instant> = None;
    let mut buf = [0u8; 128];
    loop {
        seq += 1;
        if answered_at.is_none() && driver.recv(&mut buf).is_ok() {
            answered_at = Some(Instant::now());
        }
        let since_s = answered_at.map_or(0.0, |a| a.elapsed().as_secs_f64());
        if since_s >= 1.5 || start.elapsed() > Duration::from_secs(20) {
            break;
        }
        let z = -35.0 - 6.0 * since_s.min(1.0);
        driver.send(&pose(seq, DVec3::new(0.0, 0.0, z))).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let out = child.wait_with_output().unwrap();
    let r = common::Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::new(),
    };
    let j = json(&r);
    let (header, rows) = read(&trace);
    assert_eq!(header, HEADER);
    let ticks = j["servo"]["ticks"].as_u64().unwrap();
    let n = rows.len() as u64;
    assert!(n <= ticks && ticks - n <= 5, "{n} rows, {ticks} ticks");
    assert_eq!(j["trace"]["missing_facts"], 0);
    assert_one_row_per_tick(&rows);
    assert!(j["safety"]["stale_periods"].as_u64().unwrap() >= 1);
    // The press reached the skin: contact, then the depth grows to about 1 mm and the
    // force with it.
    let contact = first(&rows, "skin_contact").expect("skin_contact");
    let deepest = rows[contact..]
        .iter()
        .map(|r| r.depth_mm)
        .fold(0.0, f64::max);
    assert!((0.3..3.0).contains(&deepest), "{deepest} mm");
    assert!(rows[contact..].iter().any(|r| r.force_n > 0.1));
    assert!(
        rows[contact..]
            .iter()
            .all(|r| r.tool == "needle" && r.tissue.is_empty())
    );
    // After the driver fell silent the rows go on (the servo's ticks, the force ramped to 0).
    let last = rows.last().unwrap();
    assert!(
        last.rendered_force_n.abs() < 1e-3,
        "{}",
        last.rendered_force_n
    );
}
