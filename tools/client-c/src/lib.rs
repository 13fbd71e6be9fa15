//! The C API of rotorhil's controller side (`include/rotorhil_client.h`): the iceoryx2 client
//! and the reference controller of the thin client crate `rotorhil-client` (the firmware core,
//! and nothing of the plant or the real-time loop), so a controller written in C talks to `rotorhild` and, if it wants, runs exactly the
//! controller `rotorhil-ctrl` runs, bit for bit.
//!
//! Every function is `extern "C"` and never unwinds into C: each body runs under
//! [`std::panic::catch_unwind`], and a failure (an error or a panic) is reported by the return
//! value plus a message for [`rotorhil_last_error`], kept per thread.
//!
//! Link a C program with `target/<profile>/librotorhil_client_c.a` and the system libraries
//! `cargo rustc -p rotorhil-client-c --lib -- --print native-static-libs` lists (on Linux:
//! `-lgcc_s -lutil -lrt -lpthread -lm -ldl -lc`); `examples/firmware.c` is a complete firmware.

// FFI: `#[no_mangle]` exports and raw pointers from C are this crate's whole purpose. Every
// pointer is checked for null before use, and the rest of each function's contract is in its
// `# Safety` section and in the C header.
#![allow(unsafe_code)]

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Duration;

use rotorhil_client::{
    builtin, AxesController, ClientError, ControllerClient, Endpoint, Manifest, SensorFrame,
    WaitMode,
};

/// The iceoryx2 node name of every client opened through this API.
pub const NODE_NAME: &str = "rotorhil-client-c";

/// `rotorhil_client` of the C header: a connection to a daemon (opaque to C).
pub struct RotorhilClient {
    inner: ControllerClient,
}

/// `rotorhil_controller` of the C header: the reference controller, one axis controller per
/// axis of a manifest (opaque to C).
pub struct RotorhilController {
    inner: AxesController,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Records `message` as this thread's last error (a NUL inside it is escaped).
fn set_error(message: &str) {
    let text = CString::new(message.replace('\0', "\\0")).unwrap_or_default();
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut slot) = e.try_borrow_mut() {
            *slot = text;
        }
    });
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> &str {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)")
}

/// Runs `body`, turning an error or a panic into `failed` and a message for
/// [`rotorhil_last_error`] prefixed with `function`.
fn guard<T>(function: &str, failed: T, body: impl FnOnce() -> Result<T, String>) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(value)) => value,
        Ok(Err(message)) => {
            set_error(&format!("{function}: {message}"));
            failed
        }
        Err(payload) => {
            set_error(&format!("{function}: panicked: {}", panic_text(&*payload)));
            failed
        }
    }
}

/// A NUL-terminated UTF-8 argument, or why not.
///
/// # Safety
/// `p` is null or points to a NUL-terminated string.
unsafe fn utf8_arg<'a>(p: *const c_char, name: &str) -> Result<&'a str, String> {
    if p.is_null() {
        return Err(format!("{name} is NULL"));
    }
    // SAFETY: not null, and NUL-terminated by the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map_err(|e| format!("{name} is not UTF-8: {e}"))
}

/// The message of this thread's last failure (`""` if nothing has failed yet). The string
/// belongs to the library and stays valid until the next failure on the same thread; a
/// successful call does not clear it.
#[no_mangle]
pub extern "C" fn rotorhil_last_error() -> *const c_char {
    let fallback = c"rotorhil_last_error: the message is not available on this thread".as_ptr();
    catch_unwind(|| {
        LAST_ERROR
            .try_with(|e| e.try_borrow().map(|s| s.as_ptr()).unwrap_or(fallback))
            .unwrap_or(fallback)
    })
    .unwrap_or(fallback)
}

/// `wait_mode` of [`rotorhil_client_open_wait`]: block on the sensor event at once.
pub const ROTORHIL_WAIT_BLOCK: c_int = 0;
/// `wait_mode`: poll and never block (a busy core).
pub const ROTORHIL_WAIT_SPIN: c_int = 1;
/// `wait_mode`: poll for `spin_ns`, then block (the default of `rotorhil_client_open`'s
/// `busy_poll == 0` and of every lockstep end).
pub const ROTORHIL_WAIT_HYBRID: c_int = 2;

/// The wait mode of C's `(wait_mode, spin_ns)` pair, or why not. `spin_ns` counts for hybrid
/// only: from 1 ns to [`WaitMode::MAX_SPIN_US`] µs, or 0 for the default budget.
pub fn wait_mode_of(wait_mode: c_int, spin_ns: u64) -> Result<WaitMode, String> {
    match wait_mode {
        ROTORHIL_WAIT_BLOCK => Ok(WaitMode::Block),
        ROTORHIL_WAIT_SPIN => Ok(WaitMode::Spin),
        ROTORHIL_WAIT_HYBRID if spin_ns == 0 => Ok(WaitMode::DEFAULT),
        ROTORHIL_WAIT_HYBRID if spin_ns <= WaitMode::MAX_SPIN_US * 1_000 => {
            Ok(WaitMode::Hybrid { spin_ns })
        }
        ROTORHIL_WAIT_HYBRID => Err(format!(
            "spin_ns {spin_ns}: the hybrid spin budget is at most {} ns (1 s)",
            WaitMode::MAX_SPIN_US * 1_000
        )),
        other => Err(format!(
            "wait_mode {other}: expected ROTORHIL_WAIT_BLOCK (0), ROTORHIL_WAIT_SPIN (1) or ROTORHIL_WAIT_HYBRID (2)"
        )),
    }
}

/// Parses a wait spec (`block`, `spin`, `hybrid`, `hybrid:<N>us`: the parser of `rotorhild
/// --wait` and `rotorhil-ctrl --wait`) into `*wait_mode` and `*spin_ns` for
/// [`rotorhil_client_open_wait`]. 0 on success, −1 on a bad spec or a NULL argument (the
/// message names the spec); the outputs are untouched on failure.
///
/// # Safety
/// `spec` is null or a NUL-terminated string; `wait_mode` and `spin_ns` are null or valid for
/// writing.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_wait_parse(
    spec: *const c_char,
    wait_mode: *mut c_int,
    spin_ns: *mut u64,
) -> c_int {
    guard("rotorhil_wait_parse", -1, || {
        // SAFETY: the caller's contract.
        let text = unsafe { utf8_arg(spec, "spec") }?;
        if wait_mode.is_null() || spin_ns.is_null() {
            return Err(format!(
                "{} is NULL",
                if wait_mode.is_null() {
                    "wait_mode"
                } else {
                    "spin_ns"
                }
            ));
        }
        let mode = WaitMode::parse(text).map_err(|e| e.to_string())?;
        let (code, ns) = match mode {
            WaitMode::Block => (ROTORHIL_WAIT_BLOCK, 0),
            WaitMode::Spin => (ROTORHIL_WAIT_SPIN, 0),
            WaitMode::Hybrid { spin_ns } => (ROTORHIL_WAIT_HYBRID, spin_ns),
        };
        // SAFETY: not null (checked), valid for writes by the caller's contract.
        unsafe {
            wait_mode.write(code);
            spin_ns.write(ns);
        }
        Ok(0)
    })
}

/// Opens (or creates, if the daemon is not up yet) the iceoryx2 services of rig `rig_name`
/// under `iceoryx2_prefix` (the daemon's `--iceoryx2-prefix`). `busy_poll != 0` spins while
/// waiting for frames; 0 waits hybrid (spins the default budget, then blocks on the sensor
/// event). [`rotorhil_client_open_wait`] chooses the mode. NULL on failure.
///
/// # Safety
/// `rig_name` and `iceoryx2_prefix` are null or NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_open(
    rig_name: *const c_char,
    iceoryx2_prefix: *const c_char,
    busy_poll: c_int,
) -> *mut RotorhilClient {
    let mode = if busy_poll != 0 {
        WaitMode::Spin
    } else {
        WaitMode::DEFAULT
    };
    // SAFETY: the caller's contract, passed on.
    unsafe { open_client("rotorhil_client_open", rig_name, iceoryx2_prefix, Ok(mode)) }
}

/// As [`rotorhil_client_open`], waiting by `wait_mode` (`ROTORHIL_WAIT_BLOCK`, `_SPIN` or
/// `_HYBRID`) with a hybrid spin budget of `spin_ns` (0: the default, 200 µs). NULL on failure,
/// a bad mode or budget included.
///
/// # Safety
/// `rig_name` and `iceoryx2_prefix` are null or NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_open_wait(
    rig_name: *const c_char,
    iceoryx2_prefix: *const c_char,
    wait_mode: c_int,
    spin_ns: u64,
) -> *mut RotorhilClient {
    // SAFETY: the caller's contract, passed on.
    unsafe {
        open_client(
            "rotorhil_client_open_wait",
            rig_name,
            iceoryx2_prefix,
            wait_mode_of(wait_mode, spin_ns),
        )
    }
}

/// The body of both open functions.
///
/// # Safety
/// `rig_name` and `iceoryx2_prefix` are null or NUL-terminated strings.
unsafe fn open_client(
    function: &str,
    rig_name: *const c_char,
    iceoryx2_prefix: *const c_char,
    mode: Result<WaitMode, String>,
) -> *mut RotorhilClient {
    guard(function, std::ptr::null_mut(), || {
        let mode = mode?;
        // SAFETY: the caller's contract.
        let rig = unsafe { utf8_arg(rig_name, "rig_name") }?;
        // SAFETY: the caller's contract.
        let prefix = unsafe { utf8_arg(iceoryx2_prefix, "iceoryx2_prefix") }?;
        let endpoint = Endpoint {
            rig: rig.to_owned(),
            prefix: prefix.to_owned(),
        };
        let inner = ControllerClient::open(&endpoint, NODE_NAME, mode)
            .map_err(|e| format!("rig {rig:?}, prefix {prefix:?}: {e}"))?;
        Ok(Box::into_raw(Box::new(RotorhilClient { inner })))
    })
}

/// Waits up to `timeout_ns` for the run's manifest (the daemon publishes it when it starts;
/// at once once read) and writes it to `*out`: 1 when written, 0 on timeout (`*out`
/// untouched), −1 on error (a manifest of another protocol version included).
///
/// # Safety
/// `client` is null or a live pointer from [`rotorhil_client_open`], used by one thread at a
/// time; `out` is null or valid for writing a `rotorhil_manifest`.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_manifest(
    client: *mut RotorhilClient,
    timeout_ns: u64,
    out: *mut Manifest,
) -> c_int {
    guard("rotorhil_client_manifest", -1, || {
        if out.is_null() {
            return Err("out is NULL".into());
        }
        // SAFETY: the caller's contract; null is checked by as_mut.
        let client = unsafe { client.as_mut() }.ok_or("client is NULL")?;
        match client.inner.manifest(Duration::from_nanos(timeout_ns)) {
            Ok(m) => {
                // SAFETY: not null, valid for writes by the caller's contract; the C struct
                // is generated from Manifest's layout (rotorhil-protocol's c_header).
                unsafe { out.write(*m) };
                Ok(1)
            }
            Err(ClientError::NoManifest { .. }) => Ok(0),
            Err(e) => Err(e.to_string()),
        }
    })
}

/// Waits up to `timeout_ns` for the next sensor frame and writes it to `*out`: 1 when a frame
/// was written, 0 on timeout (`*out` untouched), −1 on error. Reads the manifest first (within
/// the same timeout) and checks each frame against it; a frame of another protocol version is
/// an error ("protocol version N, this client speaks 2").
///
/// # Safety
/// `client` is null or a live pointer from [`rotorhil_client_open`], used by one thread at a
/// time; `out` is null or valid for writing a `rotorhil_sensor_frame`.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_next_frame(
    client: *mut RotorhilClient,
    timeout_ns: u64,
    out: *mut SensorFrame,
) -> c_int {
    guard("rotorhil_client_next_frame", -1, || {
        if out.is_null() {
            return Err("out is NULL".into());
        }
        // SAFETY: the caller's contract; null is checked by as_mut.
        let client = unsafe { client.as_mut() }.ok_or("client is NULL")?;
        match client
            .inner
            .next_frame(Duration::from_nanos(timeout_ns))
            .map_err(|e| e.to_string())?
        {
            Some(frame) => {
                // SAFETY: not null, valid for writes by the caller's contract; the C struct
                // has SensorFrame's layout (checked by rotorhil-protocol's header test).
                unsafe { out.write(frame) };
                Ok(1)
            }
            None => Ok(0),
        }
    })
}

/// Sends the command answering sensor step `answers_step`: `count` control currents (A), one
/// per axis of the manifest, in its order. 0 on success, −1 on error (a count other than the
/// manifest's `axis_count` included, or no manifest read yet). The daemon checks the values
/// (non-finite or out-of-range currents are rejected there and counted, not here).
///
/// # Safety
/// `client` is null or a live pointer from [`rotorhil_client_open`], used by one thread at a
/// time; `currents_a` is null or valid for reading `count` doubles.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_send(
    client: *mut RotorhilClient,
    answers_step: u64,
    currents_a: *const f64,
    count: usize,
) -> c_int {
    guard("rotorhil_client_send", -1, || {
        // SAFETY: the caller's contract; null is checked by as_mut.
        let client = unsafe { client.as_mut() }.ok_or("client is NULL")?;
        if currents_a.is_null() {
            return Err("currents_a is NULL".into());
        }
        // SAFETY: not null, valid for `count` reads by the caller's contract.
        let currents = unsafe { std::slice::from_raw_parts(currents_a, count) };
        client
            .inner
            .send(answers_step, currents)
            .map_err(|e| e.to_string())?;
        Ok(0)
    })
}

/// Closes a client and frees it. NULL is a no-op.
///
/// # Safety
/// `client` is null or a live pointer from [`rotorhil_client_open`], not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_client_close(client: *mut RotorhilClient) {
    guard("rotorhil_client_close", (), || {
        if !client.is_null() {
            // SAFETY: from Box::into_raw in rotorhil_client_open, by the caller's contract.
            drop(unsafe { Box::from_raw(client) });
        }
        Ok(())
    });
}

/// The built-in reference controller `name` (`"A"` or `"B"`, Table VII; `"B2"`, the two-AMB
/// rig's; either case) on every axis of `manifest`: one axis controller per axis, fed by the
/// axis's position sensor, the controller's own section for the axis's name if it has one
/// (B2's `amb1_x`, `amb1_y`), else its `x` or `y` section by the axis's direction, discretised
/// at the manifest's step and clamped to each axis's current limit
/// (`rotorhil_controller::AxesController::from_table`). NULL on failure (an unknown name, an
/// axis without a sensor, or a design the step or limit refuses).
///
/// # Safety
/// `name` is null or a NUL-terminated string; `manifest` is null or points to a manifest.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_controller_builtin(
    name: *const c_char,
    manifest: *const Manifest,
) -> *mut RotorhilController {
    guard("rotorhil_controller_builtin", std::ptr::null_mut(), || {
        // SAFETY: the caller's contract.
        let name = unsafe { utf8_arg(name, "name") }?;
        // SAFETY: the caller's contract; null is checked by as_ref.
        let manifest = unsafe { manifest.as_ref() }.ok_or("manifest is NULL")?;
        let table = builtin::builtin(name).ok_or_else(|| {
            format!("unknown built-in controller {name:?}: expected \"A\", \"B\" or \"B2\"")
        })?;
        let inner = AxesController::from_table(table, manifest).map_err(|e| {
            format!(
                "controller {} on rig {}: {e}",
                table.name,
                manifest.rig_name()
            )
        })?;
        Ok(Box::into_raw(Box::new(RotorhilController { inner })))
    })
}

/// One sample of every axis: the sensor channels' displacements (m, manifest order, e.g. the
/// frame's `sensor_m` and `sensor_count`) in, one control-current command (A) per axis out, in
/// `out_currents_a` (room for `capacity`). Returns the number of currents written (the
/// manifest's `axis_count`), or −1 on a NULL argument or too small a `capacity` (nothing steps
/// then). A non-finite input is rejected by the controller itself (its last command is held).
///
/// # Safety
/// `controller` is null or a live pointer from [`rotorhil_controller_builtin`], used by one
/// thread at a time; `sensors_m` is null or valid for reading `sensor_count` doubles;
/// `out_currents_a` is null or valid for writing `capacity` doubles.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_controller_step(
    controller: *mut RotorhilController,
    sensors_m: *const f64,
    sensor_count: usize,
    out_currents_a: *mut f64,
    capacity: usize,
) -> c_int {
    guard("rotorhil_controller_step", -1, || {
        // SAFETY: the caller's contract; null is checked by as_mut.
        let controller = unsafe { controller.as_mut() }.ok_or("controller is NULL")?;
        if sensors_m.is_null() {
            return Err("sensors_m is NULL".into());
        }
        if out_currents_a.is_null() {
            return Err("out_currents_a is NULL".into());
        }
        let axes = controller.inner.len();
        if capacity < axes {
            return Err(format!(
                "capacity {capacity}: the controller has {axes} axes"
            ));
        }
        // SAFETY: not null, valid for `sensor_count` reads by the caller's contract.
        let sensors = unsafe { std::slice::from_raw_parts(sensors_m, sensor_count) };
        let currents = controller.inner.step(sensors);
        // SAFETY: not null, valid for `capacity` ≥ `axes` writes by the caller's contract.
        let out = unsafe { std::slice::from_raw_parts_mut(out_currents_a, axes) };
        out.copy_from_slice(currents);
        Ok(axes as c_int)
    })
}

/// Frees a controller. NULL is a no-op.
///
/// # Safety
/// `controller` is null or a live pointer from [`rotorhil_controller_builtin`], not used
/// afterwards.
#[no_mangle]
pub unsafe extern "C" fn rotorhil_controller_free(controller: *mut RotorhilController) {
    guard("rotorhil_controller_free", (), || {
        if !controller.is_null() {
            // SAFETY: from Box::into_raw in rotorhil_controller_builtin, by the caller's
            // contract.
            drop(unsafe { Box::from_raw(controller) });
        }
        Ok(())
    });
}

#[cfg(test)]
mod tests;
