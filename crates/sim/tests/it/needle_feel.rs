//! The needle as felt through the servo (issue 11, item 4): on the path to the vein at 5 mm/s
//! the rendered axial force drops only at a puncture, and a needle held still in muscle with a
//! real device's position noise renders a quiet force. Run through the servo core on a
//! simulated 1 kHz clock with the virtual Touch-like handle held by the simulated hand, and
//! read from the force trace the frame loop makes of it (`clem_sim::trace`: depth, the
//! rendered force, the tissue at the tip and the `puncture:` events, per tick).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_geom::DVec3;
use clem_haptics::{
    Capabilities, DeviceError, HandModel, HapticDevice, ServoConfig, ServoCore, TargetSource,
    ToolState, VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualTarget,
};
use clem_scene::TissueRole;
use clem_scene::landmark;
use clem_sim::needle::orientation_for;
use clem_sim::{Session, SessionConfig, ToolMode, TraceRow, session_field, trace_channel};

const DT_S: f64 = 1e-3;

/// The position resolution of a Geomagic Touch, mm (3D Systems' data sheet: > 450 dpi, about
/// 0.055 mm). A still stylus reads within one count; the test draws every tick's reading
/// independently within ± half a count on each axis (a pessimistic model: a real reading
/// changes only at a count boundary, with the hand's tremor).
const TOUCH_RESOLUTION_MM: f64 = 0.055;

/// A device whose readings carry uniform noise of ± `amplitude_mm` per axis (xorshift, fixed
/// seed) and no velocity (the servo estimates it from the noisy positions, as for a Touch).
struct Noisy {
    inner: VirtualDevice,
    amplitude_mm: f64,
    state: u64,
}

impl Noisy {
    fn next(&mut self) -> f64 {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        (self.state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

impl HapticDevice for Noisy {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let mut s = self.inner.read_state()?;
        let n = DVec3::new(self.next(), self.next(), self.next()) * self.amplitude_mm;
        s.position_mm += n;
        s.velocity_mm_s = None;
        Ok(s)
    }
    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        self.inner.command_force(force_n)
    }
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }
}

/// Runs the hand along entry → aim, from 10 mm outside at `speed_mm_s` until `depth_mm`, then
/// holds for `hold_s`; returns the trace's row of every tick.
fn run(
    hand: HandModel,
    speed_mm_s: f64,
    depth_mm: f64,
    hold_s: f64,
    noise_mm: f64,
) -> Vec<TraceRow> {
    let scene = phantom();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let axis = (aim - entry).normalize();
    let q = orientation_for(axis);
    let session = Session::new(scene, SessionConfig::shipped().unwrap()).unwrap();
    let (mut field, mut view) = session_field(session, None);
    let (facts, mut tracer) = trace_channel();
    field.trace_to(facts);
    let start = entry - axis * 10.0;
    let travel_s = (depth_mm + 10.0) / speed_mm_s;
    let inner = VirtualDevice::new(
        VirtualDeviceConfig {
            clock: VirtualClock::Stepped { dt_s: DT_S },
            initial_position_mm: start,
            hand,
            ..VirtualDeviceConfig::default()
        },
        TargetSource::ScriptedPoses(Box::new(move |t| VirtualTarget {
            position_mm: start + axis * (speed_mm_s * t.min(travel_s)),
            orientation: q,
            buttons: 0,
        })),
    );
    let mut device = Noisy {
        inner,
        amplitude_mm: noise_mm,
        state: 0x9E37_79B9_7F4A_7C15,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let ticks = ((travel_s + hold_s) / DT_S) as u64;
    let mut rows = Vec::new();
    for k in 0..ticks {
        let s = core.tick(&mut device, &mut field, k as f64 * DT_S, false);
        rows.push(tracer.row(&s));
        if view.latest().metrics.finished() {
            break;
        }
    }
    assert_eq!(tracer.missing_facts(), 0);
    assert!(rows.iter().all(|r| r.tool == Some(ToolMode::Needle)));
    rows
}

/// A hand that holds the stylus on its path (a position-controlled insertion, as a
/// needle-insertion rig drives it: 50 N/mm, critically damped with the Touch's 45 g), so that
/// the depth is the path's and the force curve is the tissue's, not the hand's lunge after a pop.
fn rig() -> HandModel {
    HandModel {
        stiffness_n_per_mm: 50.0,
        damping_n_s_per_m: 95.0,
    }
}

#[test]
fn on_the_vein_path_the_force_drops_only_at_a_puncture() {
    let trace = run(rig(), 5.0, 60.0, 0.0, 0.0);
    // The depths of the trace's `puncture:` events (the skin and each membrane).
    let punctures: Vec<f64> = trace
        .iter()
        .filter(|r| r.is_puncture())
        .map(|r| r.depth_mm)
        .collect();
    assert!(
        punctures.len() >= 3,
        "the skin, the fascia and the vein wall at least: {punctures:?}"
    );
    let mut drops = 0;
    for (i, f) in trace.iter().enumerate() {
        // The largest rendered force over the last 1 mm of travel before this tick.
        let peak = trace[..i]
            .iter()
            .rev()
            .take_while(|g| f.depth_mm - g.depth_mm <= 1.0)
            .map(|g| g.rendered_force_n)
            .fold(f64::NEG_INFINITY, f64::max);
        if peak - f.rendered_force_n > 0.2 {
            drops += 1;
            // The drop happened within the last 1 mm of travel: a puncture lies within 1 mm
            // of that stretch.
            assert!(
                punctures
                    .iter()
                    .any(|p| *p >= f.depth_mm - 2.0 && *p <= f.depth_mm + 1.0),
                "a drop of {:.2} N at {:.2} mm with no puncture within 1 mm (punctures at {punctures:?})",
                peak - f.rendered_force_n,
                f.depth_mm
            );
        }
    }
    assert!(drops > 0, "the pops are felt");
    // The tissue's own force has no single-tick flips either.
    for w in trace.windows(3) {
        let dip = w[0].force_n.min(w[2].force_n) - w[1].force_n;
        assert!(
            dip < 0.2,
            "a one-tick dip of {dip:.2} N at {:.2} mm",
            w[1].depth_mm
        );
    }
}

#[test]
fn a_needle_held_in_muscle_renders_a_quiet_force() {
    // Insert to 28 mm on the vein path (through skin, fat and the fascia into the pectoralis)
    // by the simulated hand and hold for 1.5 s with the Touch's position noise; judge the last
    // second.
    let trace = run(
        HandModel::default(),
        5.0,
        28.0,
        1.5,
        TOUCH_RESOLUTION_MM / 2.0,
    );
    let held = &trace[trace.len() - 1000..];
    assert!(
        held.iter().all(|f| f.tissue == Some(TissueRole::Muscle)),
        "the tip is in muscle: {:?}",
        held.last().map(|f| f.tissue)
    );
    let n = held.len() as f64;
    let mean = held.iter().map(|f| f.rendered_force_n).sum::<f64>() / n;
    let sd = (held
        .iter()
        .map(|f| (f.rendered_force_n - mean).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    eprintln!("held in muscle: mean {mean:.3} N, sd {sd:.4} N");
    assert!(sd < 0.02, "rendered force sd {sd} N (mean {mean} N)");
    // Held, not free: the shaft's grip still pushes back on the hand.
    assert!(mean > 0.05, "{mean}");
}
