//! The servo tick allocates nothing: counted by a wrapping global allocator, for `ServoCore::tick`
//! with every device and field of the crate, and for the running servo thread as a whole.
#![allow(clippy::unwrap_used, clippy::expect_used)]
// The counting allocator needs `unsafe impl GlobalAlloc`; it only forwards to the system
// allocator. Test-only: the library itself allows unsafe code in the OpenHaptics module alone.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use clem_haptics::udp::{PosePacket, encode_pose_packet};
use clem_haptics::udp::{UdpConfig, UdpDevice};
use clem_haptics::{
    ContactPlane, ForceField, HapticDevice, LocalContact, ReferenceField, Servo, ServoConfig,
    ServoCore, StiffLayer, SurfaceField, SurfaceFieldConfig, TargetSource, VirtualClock,
    VirtualDevice, VirtualDeviceConfig,
};
use glam::{DQuat, DVec3};

struct Counting;

static ALL: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static HERE: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// counters are atomics and a const-initialised thread-local `Cell` (which never allocates).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALL.fetch_add(1, Ordering::Relaxed);
        let _ = HERE.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALL.fetch_add(1, Ordering::Relaxed);
        let _ = HERE.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn here() -> u64 {
    HERE.with(|c| c.get())
}

fn stepped() -> VirtualDeviceConfig {
    VirtualDeviceConfig {
        clock: VirtualClock::Stepped { dt_s: 1e-3 },
        initial_position_mm: DVec3::new(0.0, 0.0, -3.0),
        ..VirtualDeviceConfig::default()
    }
}

/// Ticks `core` 2000 times (after a warm-up) and returns the allocations made meanwhile.
fn count_ticks<D: HapticDevice, F: ForceField>(
    dev: &mut D,
    field: &mut F,
    mut between: impl FnMut(usize),
) -> u64 {
    let mut core = ServoCore::new(&ServoConfig::default(), &dev.capabilities());
    for i in 0..50 {
        between(i);
        core.tick(dev, field, i as f64 * 1e-3, false);
    }
    let before = here();
    for i in 50..2050 {
        between(i);
        std::hint::black_box(core.tick(dev, field, i as f64 * 1e-3, i % 700 == 0));
    }
    here() - before
}

#[test]
fn ticks_and_the_servo_thread_allocate_nothing() {
    // The counter counts.
    let before = here();
    std::hint::black_box(vec![1u8; 16]);
    assert_eq!(here() - before, 1);

    // Virtual device (mouse-driven through its lock-free target) + the surface field fed by the
    // frame thread's publisher + the reference field.
    let (mut dev, mut target) = VirtualDevice::shared(stepped());
    let (mut surface, mut publisher) = SurfaceField::new(SurfaceFieldConfig::default());
    let contact = LocalContact {
        plane: ContactPlane::new(DVec3::ZERO, DVec3::Z),
        layer: Some(StiffLayer {
            depth_mm: 8.0,
            stiffness_n_per_mm: 1.0,
            damping_n_s_per_m: 0.0,
        }),
    };
    let n = count_ticks(&mut dev, &mut surface, |i| {
        // The other threads' side of the slots, done here to keep the count in one thread;
        // it is allocation-free too.
        if i % 16 == 0 {
            publisher.publish(contact);
            target.set_position(DVec3::new(0.0, 0.0, -5.0 - (i % 100) as f64 * 0.05), 0);
        }
    });
    assert_eq!(n, 0, "virtual device + surface field");
    let mut dev = VirtualDevice::scripted(stepped(), |t| DVec3::new(t.sin(), 0.0, -4.0));
    let mut field = ReferenceField::new();
    assert_eq!(
        count_ticks(&mut dev, &mut field, |_| {}),
        0,
        "reference field"
    );

    // UDP device with a live stream of pose packets (and garbage) and forces sent back.
    let mut udp = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
    let to = udp.local_addr();
    let driver = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut seq = 0u64;
    let mut field = ReferenceField::new();
    let n = count_ticks(&mut udp, &mut field, |i| {
        seq += 1;
        let p = PosePacket {
            sequence: if i % 50 == 0 { 1 } else { seq }, // an old packet now and then
            driver_time_ns: seq * 1_000_000,
            position_mm: DVec3::new(0.0, 0.0, -2.0),
            orientation: DQuat::IDENTITY,
            velocity_mm_s: None,
            buttons: 0,
        };
        let bytes = if i % 97 == 0 {
            [0u8; clem_haptics::udp::POSE_PACKET_LEN]
        } else {
            encode_pose_packet(&p)
        };
        driver.send_to(&bytes, to).unwrap();
    });
    assert_eq!(n, 0, "UDP device");

    // The whole servo thread: nothing at all is allocated in the process while it runs and
    // this thread sleeps.
    let dev = VirtualDevice::new(
        VirtualDeviceConfig::default(),
        TargetSource::Fixed(-DVec3::Z),
    );
    let config = ServoConfig {
        record_capacity: 16,
        ..ServoConfig::default()
    };
    let mut handle = Servo::spawn(dev, ReferenceField::new(), config).unwrap();
    let records = handle.take_records().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let before = ALL.load(Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(300));
    let during = ALL.load(Ordering::Relaxed) - before;
    let report = handle.stop().unwrap();
    assert!(report.stats.ticks > 50);
    assert!(
        report.stats.records_dropped > 0,
        "the full record channel was exercised"
    );
    drop(records);
    assert_eq!(during, 0, "allocations in the process while the servo ran");
}
