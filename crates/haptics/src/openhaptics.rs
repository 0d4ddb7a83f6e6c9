use std::ffi::{CStr, c_char, c_int, c_uint, c_ulong, c_ushort, c_void};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use glam::{DMat4, DQuat, DVec3};
use libloading::Library;

use crate::device::{Capabilities, DeviceError, HapticDevice, ToolState};

// ---- hdDefines.h (OpenHaptics 3.x; hhmai/PhantomAPI include/HD/hdDefines.h) ----
/// `HD_SUCCESS`.
const HD_SUCCESS: c_uint = 0x0000;
/// `HD_CURRENT_BUTTONS` (get, HDint bitmask).
const HD_CURRENT_BUTTONS: c_uint = 0x2000;
/// `HD_CURRENT_POSITION` (get, 3 HDdouble, mm).
const HD_CURRENT_POSITION: c_uint = 0x2050;
/// `HD_CURRENT_VELOCITY` (get, 3 HDdouble, mm/s).
const HD_CURRENT_VELOCITY: c_uint = 0x2051;
/// `HD_CURRENT_TRANSFORM` (get, 16 HDdouble, column-major 4×4).
const HD_CURRENT_TRANSFORM: c_uint = 0x2052;
/// `HD_DEVICE_MODEL_TYPE` (hdGetString).
const HD_DEVICE_MODEL_TYPE: c_uint = 0x2501;
/// `HD_USABLE_WORKSPACE_DIMENSIONS` (get, 6 HDdouble: min xyz, max xyz, mm).
const HD_USABLE_WORKSPACE_DIMENSIONS: c_uint = 0x2551;
/// `HD_NOMINAL_MAX_STIFFNESS` (get, HDdouble, N/mm).
const HD_NOMINAL_MAX_STIFFNESS: c_uint = 0x2602;
/// `HD_NOMINAL_MAX_FORCE` (get, HDdouble, N).
const HD_NOMINAL_MAX_FORCE: c_uint = 0x2603;
/// `HD_NOMINAL_MAX_CONTINUOUS_FORCE` (get, HDdouble, N).
const HD_NOMINAL_MAX_CONTINUOUS_FORCE: c_uint = 0x2604;
/// `HD_CURRENT_FORCE` (set, 3 HDdouble, N).
const HD_CURRENT_FORCE: c_uint = 0x2700;
/// `HD_FORCE_OUTPUT` (hdEnable capability).
const HD_FORCE_OUTPUT: c_uint = 0x4000;
/// `HD_INVALID_HANDLE`.
const HD_INVALID_HANDLE: c_uint = 0xFFFF_FFFF;
/// `HD_MAX_SCHEDULER_PRIORITY` = `USHRT_MAX`.
const HD_MAX_SCHEDULER_PRIORITY: c_ushort = c_ushort::MAX;
/// Device errors (`HD_DEVICE_FAULT` 0x0300 … `HD_TIMER_ERROR` 0x0304): the device is unusable.
const HD_DEVICE_ERRORS: std::ops::RangeInclusive<c_uint> = 0x0300..=0x03FF;
// ---- hdScheduler.h ----
/// `HD_CALLBACK_DONE`.
const HD_CALLBACK_DONE: c_uint = 0;
/// `HD_CALLBACK_CONTINUE`.
const HD_CALLBACK_CONTINUE: c_uint = 1;

/// `HDErrorInfo` from hdDefines.h.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
struct HdErrorInfo {
    error_code: c_uint,
    internal_error_code: c_int,
    hhd: c_uint,
}

type HdSchedulerCallback = unsafe extern "C" fn(*mut c_void) -> c_uint;

/// The environment variable that may name libHD's path explicitly.
pub const LIBHD_ENV: &str = "CLEM_LIBHD";

/// The library names tried, in order, after `CLEM_LIBHD`.
pub fn default_library_names() -> &'static [&'static str] {
    if cfg!(target_os = "windows") {
        &["hd.dll", "HD.dll"]
    } else if cfg!(target_os = "macos") {
        &["libHD.dylib"]
    } else {
        &[
            "libHD.so",
            "libHD.so.3.4",
            "libHD.so.3.3",
            "libHD.so.3",
            "/usr/lib/libHD.so",
            "/usr/lib64/libHD.so",
            "/usr/local/lib/libHD.so",
        ]
    }
}

/// The libHD entry points, copied out of the loaded library (which outlives them).
#[derive(Clone, Copy)]
struct HdFns {
    init_device: unsafe extern "C" fn(*const c_char) -> c_uint,
    disable_device: unsafe extern "C" fn(c_uint),
    begin_frame: unsafe extern "C" fn(c_uint),
    end_frame: unsafe extern "C" fn(c_uint),
    get_error: unsafe extern "C" fn() -> HdErrorInfo,
    get_error_string: unsafe extern "C" fn(c_uint) -> *const c_char,
    enable: unsafe extern "C" fn(c_uint),
    get_doublev: unsafe extern "C" fn(c_uint, *mut f64),
    get_integerv: unsafe extern "C" fn(c_uint, *mut c_int),
    get_string: unsafe extern "C" fn(c_uint) -> *const c_char,
    set_doublev: unsafe extern "C" fn(c_uint, *const f64),
    start_scheduler: unsafe extern "C" fn(),
    stop_scheduler: unsafe extern "C" fn(),
    schedule_asynchronous:
        unsafe extern "C" fn(HdSchedulerCallback, *mut c_void, c_ushort) -> c_ulong,
    unschedule: unsafe extern "C" fn(c_ulong),
}

impl HdFns {
    fn load(lib: &Library) -> Result<Self, DeviceError> {
        // SAFETY: each symbol is looked up by its C name and given the signature hdDevice.h /
        // hdScheduler.h declare for it (see the module docs); the copied function pointers
        // are only called while `lib` is alive (the device stores it beside them).
        unsafe {
            Ok(Self {
                init_device: sym(lib, "hdInitDevice")?,
                disable_device: sym(lib, "hdDisableDevice")?,
                begin_frame: sym(lib, "hdBeginFrame")?,
                end_frame: sym(lib, "hdEndFrame")?,
                get_error: sym(lib, "hdGetError")?,
                get_error_string: sym(lib, "hdGetErrorString")?,
                enable: sym(lib, "hdEnable")?,
                get_doublev: sym(lib, "hdGetDoublev")?,
                get_integerv: sym(lib, "hdGetIntegerv")?,
                get_string: sym(lib, "hdGetString")?,
                set_doublev: sym(lib, "hdSetDoublev")?,
                start_scheduler: sym(lib, "hdStartScheduler")?,
                stop_scheduler: sym(lib, "hdStopScheduler")?,
                schedule_asynchronous: sym(lib, "hdScheduleAsynchronous")?,
                unschedule: sym(lib, "hdUnschedule")?,
            })
        }
    }

    /// Pops every pending HD error; returns the most recent one that is not `HD_SUCCESS`.
    fn drain_errors(&self) -> Option<HdErrorInfo> {
        let mut first = None;
        for _ in 0..32 {
            // SAFETY: hdGetError takes no arguments and returns HDErrorInfo by value; it is
            // callable from any thread once the library is loaded.
            let e = unsafe { (self.get_error)() };
            if e.error_code == HD_SUCCESS {
                break;
            }
            first.get_or_insert(e);
        }
        first
    }

    fn error_text(&self, code: c_uint) -> String {
        // SAFETY: hdGetErrorString returns a pointer to a static NUL-terminated string (or
        // null, checked below) for any code.
        let p = unsafe { (self.get_error_string)(code) };
        if p.is_null() {
            return format!("HD error {code:#06x}");
        }
        // SAFETY: non-null, NUL-terminated, static per the HD API.
        let s = unsafe { CStr::from_ptr(p) };
        format!("{} ({code:#06x})", s.to_string_lossy())
    }
}

/// Copies the function pointer `name` out of `lib`.
///
/// # Safety
/// `T` must be the function-pointer type of the C function `name`, and the pointer must not be
/// called after `lib` is dropped.
unsafe fn sym<T: Copy>(lib: &Library, name: &'static str) -> Result<T, DeviceError> {
    // SAFETY: forwarded from this function's contract.
    let symbol = unsafe { lib.get::<T>(name) }.map_err(|_| DeviceError::MissingSymbol {
        library: "libHD",
        symbol: name,
    })?;
    Ok(*symbol)
}

/// f64 values stored as bits in atomics.
#[derive(Default)]
struct AtomicF64(AtomicU64);
impl AtomicF64 {
    fn load(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    fn store(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
}

/// What the scheduler callback and the clem thread share. State is written under a sequence
/// lock (odd while writing) by the callback only.
struct Shared {
    fns: HdFns,
    device: c_uint,
    epoch: Instant,
    stop: AtomicBool,
    seq: AtomicU64,
    position_mm: [AtomicF64; 3],
    velocity_mm_s: [AtomicF64; 3],
    orientation_xyzw: [AtomicF64; 4],
    buttons: AtomicU32,
    sample_ns: AtomicU64,
    frames: AtomicU64,
    force_n: [AtomicF64; 3],
    last_error: AtomicU32,
}

/// The HD scheduler callback: one servo frame (see the module docs).
unsafe extern "C" fn servo_frame(user: *mut c_void) -> c_uint {
    // SAFETY: `user` is the address of the boxed `Shared` given to hdScheduleAsynchronous;
    // the box lives until after hdStopScheduler and hdUnschedule return (see Drop), so it is
    // valid for every invocation, and it is only read through shared references and atomics.
    let shared = unsafe { &*(user as *const Shared) };
    if shared.stop.load(Ordering::Acquire) {
        return HD_CALLBACK_DONE;
    }
    let f = &shared.fns;
    let mut position = [0f64; 3];
    let mut velocity = [0f64; 3];
    let mut transform = [0f64; 16];
    let mut buttons: c_int = 0;
    let force = [
        shared.force_n[0].load(),
        shared.force_n[1].load(),
        shared.force_n[2].load(),
    ];
    // SAFETY: called on the scheduler thread inside its callback, as the HD API requires for
    // frames; each hdGet*v buffer has the length the parameter needs (3, 3, 16 doubles, one
    // int) and hdSetDoublev(HD_CURRENT_FORCE) reads 3 doubles.
    unsafe {
        (f.begin_frame)(shared.device);
        (f.get_doublev)(HD_CURRENT_POSITION, position.as_mut_ptr());
        (f.get_doublev)(HD_CURRENT_VELOCITY, velocity.as_mut_ptr());
        (f.get_doublev)(HD_CURRENT_TRANSFORM, transform.as_mut_ptr());
        (f.get_integerv)(HD_CURRENT_BUTTONS, &mut buttons);
        (f.set_doublev)(HD_CURRENT_FORCE, force.as_ptr());
        (f.end_frame)(shared.device);
    }
    if let Some(e) = f.drain_errors() {
        shared.last_error.store(e.error_code, Ordering::Relaxed);
    }
    let rotation = DQuat::from_mat4(&DMat4::from_cols_array(&transform));
    let rotation = if rotation.is_finite() && rotation.length_squared() > 0.5 {
        rotation.normalize()
    } else {
        DQuat::IDENTITY
    };
    let now_ns = u64::try_from(shared.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);

    // Sequence lock: odd while writing.
    shared.seq.fetch_add(1, Ordering::AcqRel);
    for i in 0..3 {
        shared.position_mm[i].store(position[i]);
        shared.velocity_mm_s[i].store(velocity[i]);
    }
    let q = [rotation.x, rotation.y, rotation.z, rotation.w];
    for (cell, v) in shared.orientation_xyzw.iter().zip(q) {
        cell.store(v);
    }
    shared.buttons.store(buttons as u32, Ordering::Relaxed);
    shared.sample_ns.store(now_ns, Ordering::Relaxed);
    shared.seq.fetch_add(1, Ordering::AcqRel);
    shared.frames.fetch_add(1, Ordering::Release);
    HD_CALLBACK_CONTINUE
}

/// A Geomagic Touch / PHANToM through OpenHaptics.
///
/// The Geomagic Touch / PHANToM through the OpenHaptics HD API, loaded at run time with
/// `libloading` (`libHD.so`), so the crate builds and tests without the SDK.
///
/// How it runs: [`OpenHapticsDevice::open`] initialises the default device
/// (`hdInitDevice(HD_DEFAULT_DEVICE)`), enables force output (`hdEnable(HD_FORCE_OUTPUT)`),
/// schedules one asynchronous callback at the highest priority and starts the HD scheduler
/// (`hdStartScheduler`). The callback runs in the scheduler's own 1 kHz thread: it opens a frame
/// (`hdBeginFrame`), reads `HD_CURRENT_POSITION`, `HD_CURRENT_VELOCITY`, `HD_CURRENT_TRANSFORM`
/// and `HD_CURRENT_BUTTONS`, writes the force last commanded (`hdSetDoublev(HD_CURRENT_FORCE)`),
/// closes the frame (`hdEndFrame`) and checks `hdGetError`. It exchanges data with the clem
/// servo thread only through atomics (a sequence lock for the state), never a mutex.
///
/// HD units: positions in mm, velocity mm/s, force N, stiffness N/mm — clem's own.
///
/// The constants and signatures below are those of OpenHaptics 3.x's `hdDefines.h`,
/// `hdDevice.h` and `hdScheduler.h` (© SensAble Technologies 2004), as found in the public
/// copy `hhmai/PhantomAPI`, `include/HD/hdDefines.h` (values), and in copies of `HDDevice.h`
/// and `hdScheduler.h` (signatures: `HHD hdInitDevice(HDstring)`, `HDErrorInfo hdGetError()`,
/// `HDSchedulerHandle hdScheduleAsynchronous(HDSchedulerCallback, void*, HDushort)`,
/// `typedef unsigned long HDSchedulerHandle`, `typedef unsigned int HDCallbackCode`).
///
/// Every `unsafe` block in this module calls into libHD or dereferences the callback's user
/// pointer; each carries its SAFETY argument.
pub struct OpenHapticsDevice {
    // Field order matters for drop: `shared` must be freed after the scheduler stops (done in
    // Drop::drop) and `_lib` last of all (the fn pointers in `shared` point into it).
    shared: Box<Shared>,
    schedule: c_ulong,
    capabilities: Capabilities,
    timeout: Duration,
    _lib: Library,
}

impl std::fmt::Debug for OpenHapticsDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenHapticsDevice")
            .field("capabilities", &self.capabilities)
            .field("frames", &self.shared.frames.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

fn load_library(names: &[&str]) -> Result<Library, DeviceError> {
    let mut tried = Vec::new();
    for name in names {
        // SAFETY: loading libHD runs its initialisers; it is the vendor's library named by
        // the user or by its documented install names, loaded once per device.
        match unsafe { Library::new(*name) } {
            Ok(lib) => return Ok(lib),
            Err(_) => tried.push((*name).to_string()),
        }
    }
    Err(DeviceError::LibraryNotFound {
        library: "libHD",
        tried: tried.join(", "),
        env_var: LIBHD_ENV,
    })
}

impl OpenHapticsDevice {
    /// Opens the default device: libHD from `CLEM_LIBHD` if set, else the
    /// [default names](crate::default_library_names). Errors name libHD and every name tried when it
    /// is absent.
    pub fn open() -> Result<Self, DeviceError> {
        let env = std::env::var(LIBHD_ENV).ok().filter(|s| !s.is_empty());
        let mut names: Vec<&str> = Vec::new();
        if let Some(path) = env.as_deref() {
            names.push(path);
        }
        names.extend_from_slice(default_library_names());
        Self::open_with_library_names(&names)
    }

    /// Opens the default device with libHD loaded from the first of `names` that loads (file
    /// names or paths).
    pub fn open_with_library_names(names: &[&str]) -> Result<Self, DeviceError> {
        let lib = load_library(names)?;
        let fns = HdFns::load(&lib)?;
        fns.drain_errors();
        // SAFETY: hdInitDevice(HD_DEFAULT_DEVICE) with HD_DEFAULT_DEVICE = NULL, as
        // hdDefines.h defines it.
        let device = unsafe { (fns.init_device)(std::ptr::null()) };
        if let Some(e) = fns.drain_errors() {
            return Err(DeviceError::InitFailed(format!(
                "hdInitDevice: {}",
                fns.error_text(e.error_code)
            )));
        }
        if device == HD_INVALID_HANDLE {
            return Err(DeviceError::NotFound(
                "hdInitDevice returned HD_INVALID_HANDLE".to_string(),
            ));
        }
        let capabilities = read_capabilities(&fns);
        // SAFETY: the device was initialised above and is current.
        unsafe { (fns.enable)(HD_FORCE_OUTPUT) };
        let shared = Box::new(Shared {
            fns,
            device,
            epoch: Instant::now(),
            stop: AtomicBool::new(false),
            seq: AtomicU64::new(0),
            position_mm: Default::default(),
            velocity_mm_s: Default::default(),
            orientation_xyzw: [
                AtomicF64::default(),
                AtomicF64::default(),
                AtomicF64::default(),
                AtomicF64(AtomicU64::new(1f64.to_bits())),
            ],
            buttons: AtomicU32::new(0),
            sample_ns: AtomicU64::new(0),
            frames: AtomicU64::new(0),
            force_n: Default::default(),
            last_error: AtomicU32::new(HD_SUCCESS),
        });
        let user = (&*shared as *const Shared).cast_mut().cast::<c_void>();
        // SAFETY: `servo_frame` has the HDSchedulerCallback signature; `user` points to the
        // boxed `Shared`, which outlives the schedule (Drop stops the scheduler and
        // unschedules before the box is freed).
        let schedule = unsafe {
            let h = (fns.schedule_asynchronous)(servo_frame, user, HD_MAX_SCHEDULER_PRIORITY);
            (fns.start_scheduler)();
            h
        };
        let dev = Self {
            shared,
            schedule,
            capabilities,
            timeout: Duration::from_millis(50),
            _lib: lib,
        };
        if let Some(e) = fns.drain_errors() {
            // Dropping `dev` stops and releases everything.
            return Err(DeviceError::InitFailed(format!(
                "hdStartScheduler: {}",
                fns.error_text(e.error_code)
            )));
        }
        Ok(dev)
    }

    /// Sets how long without a new servo frame makes the device stale (50 ms by default).
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// Servo frames run by the HD scheduler so far.
    pub fn frames(&self) -> u64 {
        self.shared.frames.load(Ordering::Acquire)
    }

    /// The last HD error code the callback saw (`0`: none).
    pub fn last_error_code(&self) -> u32 {
        self.shared.last_error.load(Ordering::Relaxed)
    }

    /// Reads the state under the sequence lock (retries while the callback writes).
    fn snapshot(&self) -> Option<(ToolState, u64)> {
        let s = &*self.shared;
        for _ in 0..64 {
            let before = s.seq.load(Ordering::Acquire);
            if before % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let p = DVec3::new(
                s.position_mm[0].load(),
                s.position_mm[1].load(),
                s.position_mm[2].load(),
            );
            let v = DVec3::new(
                s.velocity_mm_s[0].load(),
                s.velocity_mm_s[1].load(),
                s.velocity_mm_s[2].load(),
            );
            let q = DQuat::from_xyzw(
                s.orientation_xyzw[0].load(),
                s.orientation_xyzw[1].load(),
                s.orientation_xyzw[2].load(),
                s.orientation_xyzw[3].load(),
            );
            let buttons = s.buttons.load(Ordering::Relaxed);
            let sample_ns = s.sample_ns.load(Ordering::Relaxed);
            std::sync::atomic::fence(Ordering::Acquire);
            if s.seq.load(Ordering::Acquire) == before {
                let state = ToolState {
                    position_mm: p,
                    orientation: q,
                    velocity_mm_s: Some(v),
                    buttons,
                    timestamp_s: sample_ns as f64 * 1e-9,
                };
                return Some((state, sample_ns));
            }
        }
        None
    }
}

fn read_capabilities(fns: &HdFns) -> Capabilities {
    let mut max_force = [0f64; 1];
    let mut continuous = [0f64; 1];
    let mut stiffness = [0f64; 1];
    let mut workspace = [0f64; 6];
    // SAFETY: the device is initialised and current; each buffer holds the number of doubles
    // its parameter returns (1, 1, 1, 6); hdGetString returns a static string or null.
    let model = unsafe {
        (fns.get_doublev)(HD_NOMINAL_MAX_FORCE, max_force.as_mut_ptr());
        (fns.get_doublev)(HD_NOMINAL_MAX_CONTINUOUS_FORCE, continuous.as_mut_ptr());
        (fns.get_doublev)(HD_NOMINAL_MAX_STIFFNESS, stiffness.as_mut_ptr());
        (fns.get_doublev)(HD_USABLE_WORKSPACE_DIMENSIONS, workspace.as_mut_ptr());
        let p = (fns.get_string)(HD_DEVICE_MODEL_TYPE);
        if p.is_null() {
            None
        } else {
            Some(CStr::from_ptr(p).to_string_lossy().into_owned())
        }
    };
    fns.drain_errors();
    let touch = Capabilities::geomagic_touch();
    let positive = |v: f64, default: f64| if v.is_finite() && v > 0.0 { v } else { default };
    let min = DVec3::new(workspace[0], workspace[1], workspace[2]);
    let max = DVec3::new(workspace[3], workspace[4], workspace[5]);
    let (workspace_min_mm, workspace_max_mm) =
        if min.is_finite() && max.is_finite() && max.cmpgt(min).all() {
            (min, max)
        } else {
            (touch.workspace_min_mm, touch.workspace_max_mm)
        };
    Capabilities {
        name: format!("OpenHaptics {}", model.unwrap_or_else(|| "device".into())),
        max_force_n: positive(max_force[0], touch.max_force_n),
        max_continuous_force_n: Some(positive(
            continuous[0],
            touch.max_continuous_force_n.unwrap_or(0.88),
        )),
        max_stiffness_n_per_mm: positive(stiffness[0], touch.max_stiffness_n_per_mm),
        workspace_min_mm,
        workspace_max_mm,
    }
}

impl HapticDevice for OpenHapticsDevice {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let code = self.shared.last_error.load(Ordering::Relaxed);
        if HD_DEVICE_ERRORS.contains(&code) {
            return Err(DeviceError::Fault { code });
        }
        if self.frames() == 0 {
            return Err(DeviceError::Stale {
                age_ms: f64::INFINITY,
            });
        }
        let (state, sample_ns) = self.snapshot().ok_or(DeviceError::Stale { age_ms: 0.0 })?;
        let now_ns = u64::try_from(self.shared.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        let age = Duration::from_nanos(now_ns.saturating_sub(sample_ns));
        if age > self.timeout {
            return Err(DeviceError::Stale {
                age_ms: age.as_secs_f64() * 1e3,
            });
        }
        if state.is_finite() {
            Ok(state)
        } else {
            Err(DeviceError::InvalidState)
        }
    }

    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        let f = if force_n.is_finite() {
            force_n
        } else {
            DVec3::ZERO
        };
        self.shared.force_n[0].store(f.x);
        self.shared.force_n[1].store(f.y);
        self.shared.force_n[2].store(f.z);
        Ok(())
    }

    fn capabilities(&self) -> Capabilities {
        self.capabilities.clone()
    }
}

impl Drop for OpenHapticsDevice {
    fn drop(&mut self) {
        let fns = self.shared.fns;
        self.command_force_zero();
        self.shared.stop.store(true, Ordering::Release);
        // SAFETY: the scheduler and schedule were started by `open`; stopping the scheduler,
        // unscheduling and disabling the device, in this order, is the HD API's documented
        // shutdown. After hdStopScheduler returns the callback no longer runs, so `shared` may
        // be freed when this returns.
        unsafe {
            (fns.stop_scheduler)();
            (fns.unschedule)(self.schedule);
            (fns.disable_device)(self.shared.device);
        }
    }
}

impl OpenHapticsDevice {
    fn command_force_zero(&mut self) {
        for c in &self.shared.force_n {
            c.store(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_library_is_reported_with_the_names_tried() {
        let names = ["/nonexistent/libHD.so", "libHD-definitely-absent.so"];
        let e = OpenHapticsDevice::open_with_library_names(&names).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("libHD was not found"), "{m}");
        assert!(m.contains("/nonexistent/libHD.so"), "{m}");
        assert!(m.contains("libHD-definitely-absent.so"), "{m}");
        assert!(m.contains(LIBHD_ENV), "{m}");
    }

    #[test]
    fn default_open_fails_cleanly_without_the_sdk() {
        // This machine has no OpenHaptics runtime; where one is installed this test only checks
        // that open() does not panic.
        match OpenHapticsDevice::open() {
            Err(DeviceError::LibraryNotFound { tried, .. }) => {
                assert!(tried.contains("libHD.so"));
            }
            Err(other) => eprintln!("libHD present but no device: {other}"),
            Ok(dev) => eprintln!("an OpenHaptics device is attached: {dev:?}"),
        }
    }
}
