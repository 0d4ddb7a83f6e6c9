//! A safety trip restarts the session's contact (issue 17, item 3): a needle tenting the skin
//! does not keep its contact point through a pose jump, so once the force has faded back in it
//! is the force of where the tool is now, not a spring stretched back to where it was. Run
//! through the servo core on a simulated 1 kHz clock with a device that reports the exact
//! poses.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_geom::DVec3;
use clem_haptics::{
    Capabilities, DeviceError, HapticDevice, SafetyMode, ServoConfig, ServoCore, ToolState,
};
use clem_scene::landmark;
use clem_sim::Record;
use clem_sim::needle::orientation_for;
use clem_sim::{Session, SessionConfig, session_field};
use glam::DQuat;

const DT_S: f64 = 1e-3;

/// Reports `pose(k)` on read `k`, with the needle's orientation.
struct Poses<F> {
    pose: F,
    orientation: DQuat,
    k: u64,
}

impl<F: FnMut(u64) -> DVec3 + Send> HapticDevice for Poses<F> {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let position_mm = (self.pose)(self.k);
        self.k += 1;
        Ok(ToolState {
            position_mm,
            orientation: self.orientation,
            timestamp_s: self.k as f64 * DT_S,
            ..ToolState::default()
        })
    }
    fn command_force(&mut self, _force_n: DVec3) -> Result<(), DeviceError> {
        Ok(())
    }
    fn capabilities(&self) -> Capabilities {
        Capabilities::geomagic_touch()
    }
}

#[test]
fn a_tenting_needle_lets_go_of_its_contact_point_through_a_pose_jump() {
    let scene = phantom().clone();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let axis = (aim - entry).normalize();
    let session = Session::new(&scene, SessionConfig::shipped().unwrap()).unwrap();
    let (tx, records) = crossbeam_channel::unbounded();
    let (mut field, mut view) = session_field(session, Some(tx));
    // Approach at 5 mm/s from 5 mm outside to 0.4 mm past the skin (tenting: the skin
    // punctures at 1 N or more), hold, then jump to 0.4 mm past the skin 30 mm away (along
    // the skin) along the same axis, and stay there.
    let index = clem_sim::layers::TissueIndex::new(&scene).unwrap();
    let at_entry = index.skin().nearest_point(entry, 5.0).unwrap();
    // Along the skin and square to the needle, so that a kept contact point would hold the
    // needle's depth and pull it back sideways.
    let side = axis.cross(at_entry.normal).normalize() * 30.0;
    let elsewhere = index
        .skin()
        .nearest_point(entry + side, 20.0)
        .expect("skin 30 mm away")
        .point;
    let mut device = Poses {
        pose: move |k: u64| {
            let s = (-5.0 + 5.0 * k as f64 * DT_S).min(0.4);
            if k >= 2000 {
                elsewhere + axis * 0.4
            } else {
                entry + axis * s
            }
        },
        orientation: orientation_for(axis),
        k: 0,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let states: Vec<_> = (0..2600)
        .map(|k| core.tick(&mut device, &mut field, k as f64 * DT_S, false))
        .collect();
    let before = states[1999];
    assert_eq!(
        view.latest().metrics.attempts,
        0,
        "the skin was not punctured"
    );
    let tenting_n = before.force_n.length();
    assert!(
        tenting_n > 0.05 && tenting_n < 1.2,
        "tenting force {tenting_n} N"
    );
    assert_eq!(states[2000].safety.mode, SafetyMode::RampingDown);
    assert!(states[2000].safety.inputs.pose_jump);
    // Ramp (50 ms) and fade (200 ms) are over by 2250; from then on the force is that of the
    // needle where it is now, pressing the skin there as deep as before, not pulled 30 mm back
    // to the old contact point (0.6 N/mm × 30 mm would be the clamp, 3.3 N).
    let after = states[2599].force_n.length();
    assert!(
        (after - tenting_n).abs() < 0.3 * tenting_n,
        "force after the trip {after} N, before {tenting_n} N"
    );
    assert!(states[2260..].iter().all(|s| s.force_n.length() < 1.5));
    let (rest, _) = view
        .latest()
        .skin_contact
        .expect("the needle touches the skin again");
    assert!(
        (rest - elsewhere).length() < 2.0 && (rest - entry).length() > 20.0,
        "the contact point is where the tool is now: {rest}, not at the entry {entry}"
    );
    // The log holds the restart: replaying its records gives the same force on every tick.
    let mut replayed = Session::new(&scene, SessionConfig::shipped().unwrap()).unwrap();
    let mut restarts = 0;
    for record in records.try_iter() {
        match record {
            Record::ContactRestart { .. } => {
                restarts += 1;
                replayed.restart_contact();
            }
            Record::Tick(t) => {
                assert_eq!(
                    replayed.tick(&t.tool, t.dt_s).force_n,
                    t.force_n,
                    "tick {}",
                    t.n
                );
            }
            _ => {}
        }
    }
    assert_eq!(restarts, 1);
}
#[test]
fn an_inserted_needle_off_its_axis_after_a_trip_is_withdrawn_and_on_it_stays_in() {
    let scene = phantom().clone();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let axis = (aim - entry).normalize();
    for (offset_mm, stays_in) in [(1.0, true), (10.0, false)] {
        let mut session = Session::new(&scene, SessionConfig::shipped().unwrap()).unwrap();
        let q = orientation_for(axis);
        let tick = |session: &mut Session, p: DVec3| {
            session.tick(
                &ToolState {
                    position_mm: p,
                    orientation: q,
                    velocity_mm_s: Some(axis * 5.0),
                    ..ToolState::default()
                },
                DT_S,
            )
        };
        let mut s = -5.0;
        while s < 8.0 {
            s += 5.0 * DT_S;
            tick(&mut session, entry + axis * s);
        }
        assert!(session.snapshot().inserted, "through the skin at 8 mm");
        session.restart_contact();
        let side = axis.cross(DVec3::Z).normalize() * offset_mm;
        tick(&mut session, entry + axis * s + side);
        assert_eq!(
            session.snapshot().inserted,
            stays_in,
            "{offset_mm} mm off axis"
        );
        assert_eq!(session.snapshot().needle_axis.is_some(), stays_in);
    }
}
