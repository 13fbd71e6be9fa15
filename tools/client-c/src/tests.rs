//! The C API called from Rust, as C would call it.

use super::*;
use rotorhil_plant::controller_spec::ControllerSpec;

fn last_error() -> String {
    // SAFETY: rotorhil_last_error always returns a valid NUL-terminated string.
    unsafe { CStr::from_ptr(rotorhil_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// A prefix no other test or run uses.
fn prefix(name: &str) -> CString {
    CString::new(format!("rhcapi{}{name}", std::process::id())).expect("no NUL")
}

/// A manifest of one radial AMB like the built-in rig's: sensors x, y linked to axes x, y.
fn manifest(period_s: f64, max_a: f64) -> Manifest {
    use rotorhil_client::v2::{name_field, AxisChannel, SensorChannel};
    let mut m = Manifest {
        sensor_count: 2,
        axis_count: 2,
        step_ns: (period_s * 1e9).round() as u64,
        ..Manifest::default()
    };
    for (i, (name, angle_rad)) in [("amb_x", 0.0), ("amb_y", std::f64::consts::FRAC_PI_2)]
        .into_iter()
        .enumerate()
    {
        m.sensors[i] = SensorChannel {
            name: name_field(name).expect("name"),
            axis: i as u8,
            angle_rad,
            ..SensorChannel::default()
        };
        m.axes[i] = AxisChannel {
            name: name_field(name).expect("name"),
            sensor: i as u8,
            angle_rad,
            current_limit_a: max_a,
            ..AxisChannel::default()
        };
    }
    m.with_id()
}

fn builtin(name: &CStr, period_s: f64, max_a: f64) -> *mut RotorhilController {
    let m = manifest(period_s, max_a);
    // SAFETY: a valid C string and manifest.
    unsafe { rotorhil_controller_builtin(name.as_ptr(), &m) }
}

/// One step of a C controller on (x, y); the currents, or None on -1.
///
/// # Safety
/// `c` is null or a live controller.
unsafe fn step(c: *mut RotorhilController, x: f64, y: f64) -> Option<(f64, f64)> {
    let mut out = [0.0; 8];
    // SAFETY: the caller's contract; valid buffers.
    let n = unsafe { rotorhil_controller_step(c, [x, y].as_ptr(), 2, out.as_mut_ptr(), 8) };
    (n == 2).then_some((out[0], out[1]))
}

#[test]
fn the_last_error_is_empty_at_first_and_kept_per_thread() {
    std::thread::spawn(|| {
        assert_eq!(last_error(), "");
        // SAFETY: a null argument is allowed.
        let m = manifest(50e-6, 2.5);
        assert!(unsafe { rotorhil_controller_builtin(std::ptr::null(), &m) }.is_null());
        let here = last_error();
        assert_eq!(here, "rotorhil_controller_builtin: name is NULL");
        std::thread::spawn(|| {
            assert_eq!(last_error(), "", "another thread's failure is not seen");
            builtin(c"Z", 50e-6, 2.5);
            assert!(last_error().contains("\"Z\""));
        })
        .join()
        .expect("inner thread");
        assert_eq!(last_error(), here, "nor does it overwrite this thread's");
        // A successful call keeps the message of the last failure.
        let c = builtin(c"B", 50e-6, 2.5);
        assert!(!c.is_null());
        assert_eq!(last_error(), here);
        // SAFETY: from rotorhil_controller_builtin.
        unsafe { rotorhil_controller_free(c) };
    })
    .join()
    .expect("test thread");
}

#[test]
fn null_pointers_are_errors_not_crashes() {
    let p = prefix("null");
    let mut frame = SensorFrame::default();
    // SAFETY: every pointer is null or valid; null is what is tested.
    unsafe {
        assert!(rotorhil_client_open(std::ptr::null(), p.as_ptr(), 0).is_null());
        assert_eq!(last_error(), "rotorhil_client_open: rig_name is NULL");
        assert!(rotorhil_client_open(c"rk4".as_ptr(), std::ptr::null(), 0).is_null());
        assert_eq!(
            last_error(),
            "rotorhil_client_open: iceoryx2_prefix is NULL"
        );

        assert_eq!(
            rotorhil_client_next_frame(std::ptr::null_mut(), 1_000, &mut frame),
            -1
        );
        assert_eq!(last_error(), "rotorhil_client_next_frame: client is NULL");
        assert_eq!(
            rotorhil_client_send(std::ptr::null_mut(), 0, [0.0, 0.0].as_ptr(), 2),
            -1
        );
        assert_eq!(last_error(), "rotorhil_client_send: client is NULL");
        rotorhil_client_close(std::ptr::null_mut());

        let client = rotorhil_client_open(c"rk4".as_ptr(), p.as_ptr(), 0);
        assert!(!client.is_null(), "{}", last_error());
        assert_eq!(
            rotorhil_client_next_frame(client, 1_000, std::ptr::null_mut()),
            -1
        );
        assert_eq!(last_error(), "rotorhil_client_next_frame: out is NULL");
        rotorhil_client_close(client);

        assert_eq!(step(std::ptr::null_mut(), 1e-6, 1e-6), None);
        assert_eq!(last_error(), "rotorhil_controller_step: controller is NULL");
        assert!(rotorhil_controller_builtin(c"B".as_ptr(), std::ptr::null()).is_null());
        assert_eq!(
            last_error(),
            "rotorhil_controller_builtin: manifest is NULL"
        );
        let c = builtin(c"B", 50e-6, 2.5);
        assert!(!c.is_null());
        let mut out = [1.0; 2];
        let sensors = [1e-6, 1e-6];
        assert_eq!(
            rotorhil_controller_step(c, std::ptr::null(), 2, out.as_mut_ptr(), 2),
            -1
        );
        assert_eq!(last_error(), "rotorhil_controller_step: sensors_m is NULL");
        assert_eq!(
            rotorhil_controller_step(c, sensors.as_ptr(), 2, std::ptr::null_mut(), 2),
            -1
        );
        assert_eq!(
            last_error(),
            "rotorhil_controller_step: out_currents_a is NULL"
        );
        assert_eq!(
            rotorhil_controller_step(c, sensors.as_ptr(), 2, out.as_mut_ptr(), 1),
            -1
        );
        assert_eq!(
            last_error(),
            "rotorhil_controller_step: capacity 1: the controller has 2 axes"
        );
        assert_eq!(out, [1.0; 2], "nothing written");
        // Nothing stepped: the first real step equals a fresh controller's.
        let fresh = builtin(c"B", 50e-6, 2.5);
        assert_eq!(step(c, 1e-6, 1e-6), step(fresh, 1e-6, 1e-6));
        rotorhil_controller_free(fresh);
        rotorhil_controller_free(c);
        rotorhil_controller_free(std::ptr::null_mut());
    }
}

#[test]
fn bad_strings_and_names_give_null_and_a_message() {
    // SAFETY: valid C strings.
    unsafe {
        let not_utf8 = c"rk\xff4";
        assert!(rotorhil_client_open(not_utf8.as_ptr(), prefix("u").as_ptr(), 0).is_null());
        assert!(
            last_error().starts_with("rotorhil_client_open: rig_name is not UTF-8"),
            "{}",
            last_error()
        );
        // iceoryx2 refuses a prefix that is not a file name.
        assert!(rotorhil_client_open(c"rk4".as_ptr(), c"a/b".as_ptr(), 0).is_null());
        assert!(
            last_error().starts_with("rotorhil_client_open: rig \"rk4\", prefix \"a/b\": "),
            "{}",
            last_error()
        );
    }
    for name in [c"C", c"", c"AB", c"../../config/controller-b.toml"] {
        assert!(builtin(name, 50e-6, 2.5).is_null(), "{name:?}");
        let text = last_error();
        assert!(
            text.starts_with("rotorhil_controller_builtin: unknown built-in controller")
                && text.ends_with("expected \"A\", \"B\" or \"B2\""),
            "{text}"
        );
    }
    assert!(builtin(c"B", 0.0, 2.5).is_null());
    assert!(
        last_error().contains("sample_period_s = 0 s"),
        "{}",
        last_error()
    );
    assert!(builtin(c"A", 50e-6, f64::NAN).is_null());
    assert!(
        last_error().contains("controller A on rig "),
        "{}",
        last_error()
    );
    assert!(builtin(c"B", 50e-6, 0.0).is_null());
    assert!(last_error().contains("min_a"), "{}", last_error());
}

/// A deterministic sequence in ±300 µm (enough to saturate the ±2.5 A clamp), with a NaN.
fn inputs(n: usize) -> Vec<(f64, f64)> {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 600.0e-6
    };
    let mut v: Vec<(f64, f64)> = (0..n).map(|_| (next(), next())).collect();
    v[n / 2].0 = f64::NAN;
    v
}

#[test]
fn the_builtin_controllers_step_like_the_rust_controller_bit_for_bit() {
    for (c_name, name) in [(c"B", "B"), (c"b", "B"), (c"A", "A")] {
        let spec = ControllerSpec::resolve(name).expect("built in");
        let mut reference = rotorhil_rt::controller_bridge::reference_controller(&spec, 50e-6, 2.5)
            .expect("design");
        let c = builtin(c_name, 50e-6, 2.5);
        assert!(!c.is_null(), "{}", last_error());
        let mut saturated = false;
        for (x, y) in inputs(20_000) {
            // SAFETY: a live controller.
            let (ix, iy) = unsafe { step(c, x, y) }.expect("steps");
            let (rx, ry) = reference.step(x, y);
            assert_eq!((ix.to_bits(), iy.to_bits()), (rx.to_bits(), ry.to_bits()));
            saturated |= rx.abs() == 2.5 || ry.abs() == 2.5;
        }
        assert!(saturated, "the sequence exercises the clamp");
        // SAFETY: from rotorhil_controller_builtin.
        let rejected = unsafe { (*c).inner.rejected_inputs() };
        assert_eq!(rejected, 1);
        assert_eq!(rejected, reference.rejected_inputs());
        // SAFETY: from rotorhil_controller_builtin.
        unsafe { rotorhil_controller_free(c) };
    }
}

#[test]
fn a_client_without_a_daemon_times_out_and_can_send() {
    let p = prefix("alone");
    // SAFETY: valid strings, a live client, a valid output.
    unsafe {
        let client = rotorhil_client_open(c"rk4".as_ptr(), p.as_ptr(), 0);
        assert!(!client.is_null(), "{}", last_error());
        let mut frame = SensorFrame {
            step: 77,
            ..SensorFrame::default()
        };
        let start = std::time::Instant::now();
        assert_eq!(
            rotorhil_client_next_frame(client, 20_000_000, &mut frame),
            0
        );
        assert!(start.elapsed() >= Duration::from_millis(20));
        assert_eq!(frame.step, 77, "untouched on timeout");
        // No manifest (no daemon): the axes are not known, a command is refused.
        assert_eq!(rotorhil_client_send(client, 0, [0.1, -0.1].as_ptr(), 2), -1);
        assert!(
            last_error().contains("no manifest read yet"),
            "{}",
            last_error()
        );
        let mut m = Manifest::default();
        assert_eq!(rotorhil_client_manifest(client, 1_000_000, &mut m), 0);
        assert_eq!(m.id, 0, "untouched on timeout");
        rotorhil_client_close(client);
        let busy = rotorhil_client_open(c"rk4".as_ptr(), p.as_ptr(), 1);
        assert!(!busy.is_null(), "{}", last_error());
        assert_eq!(rotorhil_client_next_frame(busy, 1_000_000, &mut frame), 0);
        rotorhil_client_close(busy);
    }
}

#[test]
fn the_header_declares_every_exported_function() {
    let header = include_str!("../include/rotorhil_client.h");
    let source = include_str!("lib.rs");
    let exported: Vec<&str> = source
        .split("extern \"C\" fn ")
        .skip(1)
        .filter_map(|rest| rest.split('(').next())
        .collect();
    assert_eq!(exported.len(), 11, "{exported:?}");
    for name in exported {
        assert!(
            header.contains(&format!(" {name}(")) || header.contains(&format!("*{name}(")),
            "the header lacks {name}"
        );
    }
    assert!(header.contains("#include \"rotorhil_protocol.h\""));
    assert!(header.contains("typedef struct rotorhil_client rotorhil_client;"));
    assert!(header.contains("typedef struct rotorhil_controller rotorhil_controller;"));
}

#[test]
fn the_header_gives_the_wait_modes_their_rust_values() {
    let header = include_str!("../include/rotorhil_client.h");
    for (name, value) in [
        ("ROTORHIL_WAIT_BLOCK", ROTORHIL_WAIT_BLOCK),
        ("ROTORHIL_WAIT_SPIN", ROTORHIL_WAIT_SPIN),
        ("ROTORHIL_WAIT_HYBRID", ROTORHIL_WAIT_HYBRID),
    ] {
        assert!(
            header.contains(&format!("#define {name} {value}\n")),
            "the header lacks #define {name} {value}"
        );
    }
}

#[test]
fn wait_specs_parse_through_the_shared_parser_and_bad_ones_name_the_spec() {
    let (mut mode, mut ns) = (-7, 7u64);
    // SAFETY: valid strings and outputs; null is what part of it tests.
    unsafe {
        for (spec, want) in [
            (c"block", (ROTORHIL_WAIT_BLOCK, 0)),
            (c"spin", (ROTORHIL_WAIT_SPIN, 0)),
            (c"hybrid", (ROTORHIL_WAIT_HYBRID, WaitMode::DEFAULT_SPIN_NS)),
            (c"hybrid:30us", (ROTORHIL_WAIT_HYBRID, 30_000)),
        ] {
            assert_eq!(rotorhil_wait_parse(spec.as_ptr(), &mut mode, &mut ns), 0);
            assert_eq!((mode, ns), want, "{spec:?}");
        }
        for bad in [c"busy", c"hybrid:0us", c"hybrid:5ms", c""] {
            assert_eq!(rotorhil_wait_parse(bad.as_ptr(), &mut mode, &mut ns), -1);
            let text = last_error();
            let spec = bad.to_str().expect("UTF-8");
            assert!(
                text.starts_with(&format!("rotorhil_wait_parse: wait mode {spec:?}: ")),
                "{text}"
            );
            assert_eq!((mode, ns), (ROTORHIL_WAIT_HYBRID, 30_000), "untouched");
        }
        assert_eq!(
            rotorhil_wait_parse(std::ptr::null(), &mut mode, &mut ns),
            -1
        );
        assert_eq!(last_error(), "rotorhil_wait_parse: spec is NULL");
        assert_eq!(
            rotorhil_wait_parse(c"spin".as_ptr(), std::ptr::null_mut(), &mut ns),
            -1
        );
        assert_eq!(last_error(), "rotorhil_wait_parse: wait_mode is NULL");
    }
}

#[test]
fn open_wait_takes_each_mode_and_refuses_a_bad_one() {
    assert_eq!(wait_mode_of(ROTORHIL_WAIT_BLOCK, 99), Ok(WaitMode::Block));
    assert_eq!(wait_mode_of(ROTORHIL_WAIT_SPIN, 0), Ok(WaitMode::Spin));
    assert_eq!(wait_mode_of(ROTORHIL_WAIT_HYBRID, 0), Ok(WaitMode::DEFAULT));
    assert_eq!(
        wait_mode_of(ROTORHIL_WAIT_HYBRID, 500),
        Ok(WaitMode::Hybrid { spin_ns: 500 })
    );
    let p = prefix("wait");
    // SAFETY: valid strings; every client opened is closed.
    unsafe {
        for mode in [
            ROTORHIL_WAIT_BLOCK,
            ROTORHIL_WAIT_SPIN,
            ROTORHIL_WAIT_HYBRID,
        ] {
            let c = rotorhil_client_open_wait(c"rk4".as_ptr(), p.as_ptr(), mode, 0);
            assert!(!c.is_null(), "{}", last_error());
            let mut frame = SensorFrame::default();
            assert_eq!(rotorhil_client_next_frame(c, 2_000_000, &mut frame), 0);
            rotorhil_client_close(c);
        }
        assert!(rotorhil_client_open_wait(c"rk4".as_ptr(), p.as_ptr(), 3, 0).is_null());
        assert!(
            last_error().starts_with("rotorhil_client_open_wait: wait_mode 3: expected"),
            "{}",
            last_error()
        );
        assert!(rotorhil_client_open_wait(
            c"rk4".as_ptr(),
            p.as_ptr(),
            ROTORHIL_WAIT_HYBRID,
            2_000_000_000
        )
        .is_null());
        assert!(
            last_error().starts_with("rotorhil_client_open_wait: spin_ns 2000000000"),
            "{}",
            last_error()
        );
    }
}

#[test]
fn b2_on_the_two_amb_rig_steps_like_the_plants_spec_axis_by_axis_bit_for_bit() {
    // The C library builds B2 from the data (no plant); rotorhil-ctrl and the daemon from the
    // plant's spec, each axis its own section (`for_axis`): the same bits on every axis.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rk4-two-amb.toml");
    let rig = rotorhil_plant::rig::Rig::load(std::path::Path::new(path)).expect("two-AMB rig");
    let m = rotorhil_plant::manifest::manifest(&rig);
    assert_eq!(m.axis_count, 4);
    let spec = ControllerSpec::resolve("B2").expect("built in");
    let mut reference = AxesController::with_designs(&m, |a| {
        rotorhil_rt::controller_bridge::axis_design(
            spec.for_axis(rotorhil_client::v2::name_str(&a.name), a.angle_rad),
            spec.total_gain,
        )
    })
    .expect("reference");
    // SAFETY: a valid C string and manifest.
    let c = unsafe { rotorhil_controller_builtin(c"B2".as_ptr(), &m) };
    assert!(!c.is_null(), "{}", last_error());
    let sensors = usize::from(m.sensor_count);
    let mut out = [0.0; 8];
    for (k, (x, y)) in inputs(4_000).into_iter().enumerate() {
        let s: Vec<f64> = (0..sensors)
            .map(|i| if i % 2 == 0 { x } else { y } * (1.0 + 0.1 * i as f64))
            .map(|v| if k % 7 == 3 { -v } else { v })
            .collect();
        // SAFETY: a live controller, valid buffers.
        let n = unsafe { rotorhil_controller_step(c, s.as_ptr(), s.len(), out.as_mut_ptr(), 8) };
        assert_eq!(n, 4);
        let want: Vec<u64> = reference.step(&s).iter().map(|v| v.to_bits()).collect();
        let got: Vec<u64> = out[..4].iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want, "step {k}");
    }
    // And amb1 really has its own sections (not B's): B on all four axes differs.
    let mut b = AxesController::from_table(&builtin::B, &m).expect("B");
    let mut b2 = AxesController::from_table(&builtin::B2, &m).expect("B2");
    let s = [1e-5; 16];
    let (ib, ib2) = (
        b.step(&s[..sensors]).to_vec(),
        b2.step(&s[..sensors]).to_vec(),
    );
    assert_ne!(ib[..2], ib2[..2], "amb1: B2's own sections");
    assert_eq!(ib[2..], ib2[2..], "amb2: B's");
    // SAFETY: from rotorhil_controller_builtin.
    unsafe { rotorhil_controller_free(c) };
}
