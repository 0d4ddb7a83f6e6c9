//! The needle as felt through the servo (issue 11, item 4): on the path to the vein at 5 mm/s
//! the rendered axial force drops only at a puncture, and a needle held still in muscle with a
//! real device's position noise renders a quiet force. Run through the servo core on a
//! simulated 1 kHz clock with the virtual Touch-like handle held by the simulated hand.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::scene::landmark;
use clem_anatomy::{Scene, TissueRole, builtin_scene};
use clem_geom::DVec3;
use clem_haptics::{
    Capabilities, DeviceError, HandModel, HapticDevice, ServoConfig, ServoCore, TargetSource,
    ToolState, VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualTarget,
};
use clem_sim::needle::{NeedleEvent, orientation_for};
use clem_sim::record::Record;
use clem_sim::{Session, SessionConfig, field::session_field};
use std::sync::OnceLock;

const DT_S: f64 = 1e-3;

fn scene() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| builtin_scene(None).unwrap().0)
}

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

/// One tick as felt: depth of the tool along the axis past the entry, mm; the tissue's and
/// the rendered resisting force along the axis, N; the tip tissue.
struct Felt {
    depth_mm: f64,
    tissue_n: f64,
    rendered_n: f64,
    tip: Option<TissueRole>,
}

/// Runs the hand along entry → aim, from 10 mm outside at `speed_mm_s` until `depth_mm`, then
/// holds for `hold_s`; returns each tick and the depths of the punctures (skin and membranes).
fn run(
    hand: HandModel,
    speed_mm_s: f64,
    depth_mm: f64,
    hold_s: f64,
    noise_mm: f64,
) -> (Vec<Felt>, Vec<f64>) {
    let scene = scene();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let axis = (aim - entry).normalize();
    let q = orientation_for(axis);
    let (tx, rx) = crossbeam_channel::unbounded();
    let session = Session::new(scene, SessionConfig::shipped().unwrap()).unwrap();
    let (mut field, mut view) = session_field(session, Some(tx));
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
    let mut felt = Vec::new();
    let mut punctures = Vec::new();
    for k in 0..ticks {
        let s = core.tick(&mut device, &mut field, k as f64 * DT_S, false);
        let depth_mm = (s.tool.position_mm - entry).dot(axis);
        for r in rx.try_iter() {
            if let Record::Event {
                event: NeedleEvent::SkinPuncture { .. } | NeedleEvent::Entered { .. },
                ..
            } = r
            {
                punctures.push(depth_mm);
            }
        }
        let snapshot = view.latest();
        felt.push(Felt {
            depth_mm,
            tissue_n: -s.field_force_n.dot(axis),
            rendered_n: -s.force_n.dot(axis),
            tip: snapshot.tip_tissue,
        });
        if snapshot.metrics.finished() {
            break;
        }
    }
    (felt, punctures)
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
    let (felt, punctures) = run(rig(), 5.0, 60.0, 0.0, 0.0);
    assert!(
        punctures.len() >= 2,
        "skin and the vein wall at least: {punctures:?}"
    );
    let mut drops = 0;
    for (i, f) in felt.iter().enumerate() {
        // The largest force over the last 1 mm of travel before this tick.
        let peak = felt[..i]
            .iter()
            .rev()
            .take_while(|g| f.depth_mm - g.depth_mm <= 1.0)
            .map(|g| g.rendered_n)
            .fold(f64::NEG_INFINITY, f64::max);
        if peak - f.rendered_n > 0.2 {
            drops += 1;
            // The drop spans the last 1 mm of travel: a puncture within 1 mm of that stretch.
            assert!(
                punctures
                    .iter()
                    .any(|p| *p >= f.depth_mm - 2.0 && *p <= f.depth_mm + 1.0),
                "a drop of {:.2} N at {:.2} mm with no puncture within 1 mm (punctures at {punctures:?})",
                peak - f.rendered_n,
                f.depth_mm
            );
        }
    }
    assert!(drops > 0, "the pops are felt");
    // The tissue's own force has no single-tick flips either.
    for w in felt.windows(3) {
        let dip = w[0].tissue_n.min(w[2].tissue_n) - w[1].tissue_n;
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
    let (felt, _) = run(
        HandModel::default(),
        5.0,
        28.0,
        1.5,
        TOUCH_RESOLUTION_MM / 2.0,
    );
    let held = &felt[felt.len() - 1000..];
    assert!(
        held.iter().all(|f| f.tip == Some(TissueRole::Muscle)),
        "the tip is in muscle: {:?}",
        held.last().map(|f| f.tip)
    );
    let n = held.len() as f64;
    let mean = held.iter().map(|f| f.rendered_n).sum::<f64>() / n;
    let sd = (held
        .iter()
        .map(|f| (f.rendered_n - mean).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    eprintln!("held in muscle: mean {mean:.3} N, sd {sd:.4} N");
    assert!(sd < 0.02, "rendered force sd {sd} N (mean {mean} N)");
    // Held, not free: the shaft's grip still pushes back on the hand.
    assert!(mean > 0.05, "{mean}");
}
