//! The servo tick with the field the product runs allocates nothing (issue 15 item 4): the
//! session's `SessionField` on the built-in phantom, with its log's record channel and the
//! force trace's facts channel open, ticked by `ServoCore` through a needle insertion from the
//! insertion site into the vein and then a palpation at the clavicle point. Counted by
//! `allocation_counter` (its global allocator) around each tick.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_haptics::{
    BUTTON_2, HapticDevice, ServoConfig, ServoCore, VirtualClock, VirtualDevice,
    VirtualDeviceConfig, VirtualTarget,
};
use clem_scene::landmark;
use clem_sim::Record;
use clem_sim::needle::orientation_for;
use clem_sim::{Session, SessionConfig, session_field, trace_channel};

#[test]
fn the_session_field_ticks_through_insertion_and_palpation_without_allocating() {
    // The counter counts.
    let one = allocation_counter::measure(|| {
        std::hint::black_box(vec![1u8; 16]);
    });
    assert_eq!(one.count_total, 1);
    let scene = phantom().clone();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let clavicle = scene.landmark(landmark::CLAVICLE_POINT).unwrap();
    let axis = (aim - entry).normalize();
    let depth_mm = (aim - entry).length() + 3.0;
    // 0–1 s: approach from 10 mm out; 1–6 s: in along the axis at 10 mm/s to past the target;
    // 6–8 s: out; 8–12 s: the finger pressed 3 mm at the clavicle point.
    let plan = move |t: f64| {
        if t < 8.0 {
            let d = if t < 1.0 {
                -10.0 + 10.0 * t
            } else if t < 6.0 {
                ((t - 1.0) * 10.0).min(depth_mm)
            } else {
                depth_mm * (1.0 - (t - 6.0) / 1.0).max(0.0) - 10.0 * (t - 7.0).max(0.0)
            };
            VirtualTarget {
                position_mm: entry + d * axis,
                orientation: orientation_for(axis),
                buttons: 0,
            }
        } else {
            let d = (-5.0 + 8.0 * (t - 8.0)).min(3.0);
            VirtualTarget {
                position_mm: clavicle + d * axis,
                orientation: orientation_for(axis),
                buttons: BUTTON_2,
            }
        }
    };
    let mut device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: entry - 10.0 * axis,
            clock: VirtualClock::Stepped { dt_s: 1e-3 },
            ..VirtualDeviceConfig::default()
        },
        plan,
    );
    let session = Session::new(&scene, SessionConfig::default()).unwrap();
    let (records_tx, records) = crossbeam_channel::bounded::<Record>(1 << 16);
    let (mut field, mut view) = session_field(session, Some(records_tx));
    let (facts, _tracer) = trace_channel();
    field.trace_to(facts);
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let ticks = 12_000;
    let mut allocated = 0;
    let mut events = 0;
    for i in 0..ticks {
        let info = allocation_counter::measure(|| {
            std::hint::black_box(core.tick(&mut device, &mut field, i as f64 * 1e-3, false));
        });
        if i >= 50 {
            allocated += info.count_total;
        }
        // The recorder's side, outside the count: keep the channel from filling.
        if i % 1000 == 0 {
            events += records
                .try_iter()
                .filter(|r| matches!(r, Record::Event { .. }))
                .count();
        }
    }
    events += records
        .try_iter()
        .filter(|r| matches!(r, Record::Event { .. }))
        .count();
    let s = view.latest();
    println!(
        "{ticks} ticks: {events} events, outcome {}, finger mode at the end: {:?}; closest \
         approach to the artery {:?} mm, to the pleura {:?} mm",
        s.metrics.outcome().name(),
        s.mode,
        s.metrics.closest_artery_mm,
        s.metrics.closest_pleura_mm
    );
    // The near misses are measured on the way (the vein path passes the artery at some mm).
    let artery = s
        .metrics
        .closest_artery_mm
        .expect("the artery is within range");
    assert!(
        artery > 0.5 && artery < 30.0,
        "closest approach to the artery {artery} mm"
    );
    assert!(
        events >= 3,
        "the needle touched, punctured and entered: {events}"
    );
    assert!(s.metrics.finished(), "the insertion reached an outcome");
    assert_eq!(
        s.mode,
        clem_sim::ToolMode::Palpate,
        "the run ended palpating"
    );
    assert_eq!(allocated, 0, "allocations in the ticks");
}
