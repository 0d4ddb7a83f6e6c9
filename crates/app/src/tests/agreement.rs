//! Visual–haptic agreement on the built-in phantom: the trainer's runtime (a `LiveSession`:
//! the real 1 kHz servo running the session on a virtual device pressed into the skin) gives
//! a frame whose skin is deformed from the servo's latest snapshot — with the session's own
//! profile, at the snapshot's contact — and the frame path (`view3d::apply_frame`) uploads
//! exactly the vertices that moved, while the force felt is that profile's stiffness times
//! the same dent; under a fingertip the skin follows the tip exactly.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::device::{DeviceChoice, open_device};
use crate::loading::{PreparedScene, prepare};
use crate::panels::StereoSettings;
use crate::tests::common::phantom;
use crate::view3d::{add_scene, apply_frame, frame_desc};
use clem_haptics::{BUTTON_2, DeviceModel, VirtualTarget};
use clem_model::{AnyProfile, Profile};
use clem_render::{Camera, OffscreenRenderer, Quality};
use clem_sim::needle::orientation_for;
use clem_sim::{LiveOptions, LiveSession, SessionConfig, ToolMode};
use glam::DVec3;
use std::time::{Duration, Instant};

fn prepared() -> PreparedScene {
    prepare(phantom().clone(), SessionConfig::shipped().unwrap()).unwrap()
}

/// Presses the virtual device `depth_mm` past the start point along the inward direction
/// (with `buttons`) through a live session's real servo, waits for the tool to settle in
/// contact, and returns the live session (still running).
fn press(p: &PreparedScene, depth_mm: f64, buttons: u32) -> LiveSession {
    let into = -p.start_normal;
    let outside = p.start_mm - 5.0 * into;
    let mut opened = open_device(
        &DeviceChoice::Virtual,
        DeviceModel::Touch,
        outside,
        p.start_mm,
    )
    .unwrap();
    let mut live = LiveSession::start(
        &p.scene,
        opened.device,
        p.config.clone(),
        LiveOptions::default(),
    )
    .unwrap();
    let setter = opened.setter.as_mut().unwrap();
    let target = |d: f64| VirtualTarget {
        position_mm: p.start_mm + d * into,
        orientation: orientation_for(into),
        buttons,
    };
    // Hover first (so palpation starts outside the skin), then press.
    setter.set(target(-3.0));
    std::thread::sleep(Duration::from_millis(200));
    setter.set(target(depth_mm));
    let start = Instant::now();
    let mut last = live.snapshot();
    loop {
        std::thread::sleep(Duration::from_millis(100));
        let s = live.snapshot();
        let settled = s.skin_contact.is_some() && (s.tip_mm - last.tip_mm).length() < 0.01;
        last = s;
        if settled || start.elapsed() > Duration::from_secs(5) {
            break;
        }
    }
    assert!(last.tick > 100, "the servo ran ({} ticks)", last.tick);
    live
}

#[test]
fn drawn_dent_and_felt_force_come_from_the_same_snapshot_and_profile() {
    let mut p = prepared();
    // 3 mm of hand travel: with the lightly damped hand's overshoot the tip reaches about
    // 4.5 mm, short of the 5.9 mm where the skin (0.205 N/mm) reaches its 1.2 N puncture.
    let mut live = press(&p, 3.0, 0);
    let rest: Vec<DVec3> = live.skin().positions().to_vec();
    // The frame path, on a real (software) GPU when there is one.
    let mut renderer = OffscreenRenderer::new().unwrap();
    let meshes = add_scene(&mut renderer, &p.scene, p.skin_index, 1.0, Quality::Full).unwrap();
    let frame = live.frame().unwrap();
    let s = frame.snapshot;
    assert_eq!(s.mode, ToolMode::Needle);
    assert!(!s.inserted, "3 mm of hand travel only tents the skin");
    let (contact, tip) = s.skin_contact.expect("the needle tents the skin");
    assert_eq!(tip, s.tip_mm, "the dent is drawn to the tool's tip");
    let dent = tip - contact;
    println!(
        "needle tenting: dent {:.2} mm, axial force {:.3} N after {} servo ticks",
        dent.length(),
        s.axial_n,
        s.tick
    );
    assert!(dent.length() > 0.5, "dent {} mm", dent.length());

    let uploaded = apply_frame(&mut renderer, &meshes, &mut p.uploader, &frame)
        .unwrap()
        .expect("the dent changes vertices");
    let profile = p.config.skin.needle.profile;
    let drawn = frame.positions;
    let reported: std::collections::HashSet<u32> = frame.moved.iter().copied().collect();
    assert_eq!(reported.len(), frame.moved.len(), "each moved vertex once");
    let mut moved = 0;
    for (i, (r0, r1)) in rest.iter().zip(drawn).enumerate() {
        let r = (*r0 - contact).length();
        let expected = if r <= profile.radius_mm() {
            *r0 + profile.weight(r) * dent
        } else {
            *r0
        };
        assert!(
            (*r1 - expected).length() < 1e-9,
            "vertex {i} at r = {r:.2} mm: drawn {r1} expected {expected}"
        );
        if *r1 != *r0 {
            moved += 1;
            assert!(
                reported.contains(&(i as u32)),
                "vertex {i} moved unreported"
            );
        }
    }
    assert!(moved > 10, "{moved} vertices moved");
    // Every moved vertex went to the GPU (with its neighbours), and only a small part of the
    // skin was written.
    assert!(
        uploaded.vertices >= moved && uploaded.vertices < drawn.len() / 4,
        "{moved} moved, {uploaded:?}"
    );
    println!("{moved} vertices moved, {uploaded:?} of {}", drawn.len());
    // The force felt: the same profile's stiffness times the same dent, along the needle.
    let k = p.config.skin.needle.stiffness_n_per_mm;
    let axial_depth = dent.dot(s.direction);
    let expected = -k * axial_depth;
    assert!(
        (s.axial_n - expected).abs() < 0.05 * expected.abs() + 0.02,
        "axial force {} N, stiffness × dent {} N",
        s.axial_n,
        expected
    );
}

#[test]
fn under_a_fingertip_the_skin_follows_the_tip_and_the_pixels_change_there() {
    let mut p = prepared();
    let mut live = press(&p, 3.0, BUTTON_2);
    let rest: Vec<DVec3> = live.skin().positions().to_vec();
    let frame = live.frame().unwrap();
    let s = frame.snapshot;
    assert_eq!(s.mode, ToolMode::Palpate);
    let (contact, tip) = s.skin_contact.expect("the finger presses the skin");
    assert!(
        (tip - contact).length() > 0.1,
        "dent {}",
        (tip - contact).length()
    );
    let mut renderer = OffscreenRenderer::new().unwrap();
    let meshes = add_scene(&mut renderer, &p.scene, p.skin_index, 1.0, Quality::Full).unwrap();
    let into = -p.start_normal;
    let camera = Camera::look_at(p.start_mm - 120.0 * into, p.start_mm, 30f64.to_radians());
    let desc = frame_desc(240, 180, camera, &StereoSettings::default());
    let before = renderer.render_image(&desc).unwrap();
    apply_frame(&mut renderer, &meshes, &mut p.uploader, &frame).unwrap();
    let AnyProfile::Continuum(finger) = p.config.skin.finger.profile else {
        panic!("the shipped finger set is a continuum profile");
    };
    let a = finger.contact_radius_mm();
    let mut under = 0;
    for (r0, r1) in rest.iter().zip(frame.positions) {
        if (*r0 - contact).length() < a {
            under += 1;
            // Inside the finger's contact disk the skin moves with the tip.
            assert!((*r1 - *r0 - (tip - contact)).length() < 1e-9);
        }
    }
    assert!(under > 5, "{under} vertices under the fingertip");
    println!(
        "finger: dent {:.2} mm, {under} skin vertices under the fingertip follow the tip",
        (tip - contact).length()
    );
    let after = renderer.render_image(&desc).unwrap();
    let changed: Vec<(u32, u32)> = before
        .enumerate_pixels()
        .filter(|(x, y, px)| {
            let q = after.get_pixel(*x, *y);
            px.0.iter().zip(q.0).any(|(a, b)| a.abs_diff(b) > 8)
        })
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(!changed.is_empty(), "the dent changes the picture");
    // Only around the contact, which is in the middle of this view: nothing changes in the
    // corners (the dent's radius is 20 mm, the view about 64 mm wide here).
    for (x, y) in changed {
        let (dx, dy) = (f64::from(x) - 120.0, f64::from(y) - 90.0);
        assert!(
            dx.hypot(dy) < 120.0,
            "pixel {x},{y} changed far from the contact"
        );
    }
}
