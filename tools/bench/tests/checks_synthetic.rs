//! Checks on synthetic frames: each verdict, measured value and failing interval.

use rotorhil_bench::checks::{CheckSpec, Context, Frame, MAX_TRACE_POINTS};
use rotorhil_bench::result::CheckResult;

const STEP_S: f64 = 50e-6;

fn ctx(duration_s: f64) -> Context {
    Context {
        duration_s,
        step_s: STEP_S,
        touchdown_clearance_m: 200e-6,
        current_limit_a: 3.0,
        manifest: rotorhil_plant::manifest::manifest(
            &rotorhil_plant::rig::Rig::builtin().expect("rig"),
        ),
        touchdown_bearings: vec!["amb".into()],
        summary: serde_json::json!({
            "late_commands": 3,
            "safe_action_steps": 0,
            "missed_deadlines": 0,
            "rejected_commands": {"total": 0},
            "sensor_digest": "ab".repeat(32),
            "latency": {"command_latency_ns": {"count": 10, "p50": 1000, "p90": 2000, "p99": 30000, "p999": 40000, "max": 50000},
                        "controller_response_ns": {"count": 0, "p50": 0, "p90": 0, "p99": 0, "p999": 0, "max": 0}}
        }),
        bless: false,
    }
}

fn spec(toml_text: &str) -> CheckSpec {
    #[derive(serde::Deserialize)]
    struct W {
        check: Vec<CheckSpec>,
    }
    let w: W = toml::from_str(&format!("[[check]]\n{toml_text}")).expect("check parses");
    w.check.into_iter().next().unwrap()
}

/// Runs a check over `duration_s` of frames made by `f(t)`.
fn eval(text: &str, duration_s: f64, f: impl Fn(f64) -> Frame) -> Result<CheckResult, String> {
    let c = ctx(duration_s);
    let s = spec(text);
    s.validate(duration_s).map_err(|e| format!("{e:?}"))?;
    let mut e = s.evaluator(&c).expect("evaluator");
    let n = (duration_s / STEP_S).round() as u64;
    for k in 0..n {
        let t = k as f64 * STEP_S;
        let mut fr = f(t);
        fr.t_s = t;
        e.feed(&fr);
    }
    e.finish(&c)
}

fn amb_x(v: f64) -> Frame {
    Frame {
        sensed_m: {
            let mut s = [0.0; 16];
            s[0] = v;
            s
        },
        true_m: {
            let mut t = [0.0; 16];
            t[0] = v;
            t
        },
        touchdown_m: [[v, 0.0]; 8],
        ..Frame::default()
    }
}

#[test]
fn displacement_max_finds_the_excursion_and_its_interval() {
    let r = eval(
        "kind = \"displacement\"\nsignal = \"amb_x\"\nstat = \"max\"\nlimit_m = 10e-6",
        1.0,
        |t| {
            amb_x(if (0.3..0.4).contains(&t) {
                -20e-6
            } else {
                1e-6
            })
        },
    )
    .unwrap();
    assert!(!r.passed);
    assert_eq!(r.measured, 20e-6);
    let tr = r.trace.unwrap();
    let (a, b) = tr.failing_s.unwrap();
    assert!((a - 0.3).abs() < 1e-3 && (b - 0.4).abs() < 1e-3, "{a} {b}");
    assert!(tr.time_s.len() <= MAX_TRACE_POINTS);
    assert_eq!(tr.limit_lines, vec![10e-6, -10e-6]);
}

#[test]
fn displacement_window_excludes_what_lies_outside() {
    let r = eval(
        "kind = \"displacement\"\nsignal = \"amb_x\"\nstat = \"max\"\nfrom_s = 0.5\nlimit_m = 10e-6",
        1.0,
        |t| amb_x(if t < 0.2 { 1e-3 } else { 2e-6 }),
    )
    .unwrap();
    assert!(r.passed, "{}", r.detail);
    assert_eq!(r.measured, 2e-6);
}

#[test]
fn rms_and_peak_to_peak_of_a_sine() {
    let sine = |t: f64| amb_x(5e-6 * (2.0 * std::f64::consts::PI * 100.0 * t).sin());
    let rms = eval(
        "kind = \"displacement\"\nsignal = \"amb_x\"\nstat = \"rms\"\nlimit_m = 3e-6",
        1.0,
        sine,
    )
    .unwrap();
    assert!(
        (rms.measured - 5e-6 / 2f64.sqrt()).abs() < 1e-8,
        "{}",
        rms.measured
    );
    assert!(FAILS(&rms));
    let pp = eval(
        "kind = \"displacement\"\nsignal = \"amb_x\"\nstat = \"peak_to_peak\"\nlimit_m = 11e-6",
        1.0,
        sine,
    )
    .unwrap();
    assert!((pp.measured - 10e-6).abs() < 1e-9 && pp.passed);
}

#[allow(non_snake_case)]
fn FAILS(r: &CheckResult) -> bool {
    !r.passed && r.trace.as_ref().and_then(|t| t.failing_s).is_some()
}

#[test]
fn true_signals_and_radii_come_from_the_state() {
    let r = eval(
        "kind = \"displacement\"\nsignal = \"touchdown_radius\"\nstat = \"max\"\nlimit_m = 1e-3",
        0.1,
        |_| Frame {
            touchdown_m: {
                let mut t = [[0.0; 2]; 8];
                t[0] = [3e-6, 4e-6];
                t
            },
            ..Frame::default()
        },
    )
    .unwrap();
    assert!((r.measured - 5e-6).abs() < 1e-15);
}

#[test]
fn iso_zone_grades_against_c_min() {
    // 70 µm of 200 µm: 0.35 C_min, zone B.
    let text = |z: &str| format!("kind = \"iso14839_2_zone\"\nzone = \"{z}\"");
    let b = eval(&text("B"), 0.1, |_| amb_x(70e-6)).unwrap();
    assert!(b.passed && b.detail.starts_with("zone B"), "{}", b.detail);
    assert_eq!(b.limit, 0.4 * 200e-6);
    let a = eval(&text("A"), 0.1, |_| amb_x(70e-6)).unwrap();
    assert!(!a.passed);
    // A diverged plant (NaN) is zone D.
    let d = eval(&text("C"), 0.1, |_| amb_x(f64::NAN)).unwrap();
    assert!(!d.passed && d.detail.starts_with("zone D"), "{}", d.detail);
}

#[test]
fn touchdown_contacts_count_rising_edges_in_the_window() {
    // In contact for 10 ms at 0.1, 0.3 and 0.5 s.
    let f = |t: f64| Frame {
        in_contact: [0.1, 0.3, 0.5].iter().any(|s| t >= *s && t < s + 0.01),
        ..Frame::default()
    };
    let all = eval("kind = \"touchdown_contacts\"\nmax_count = 2", 1.0, f).unwrap();
    assert_eq!(all.measured, 3.0);
    assert!(!all.passed);
    let later = eval(
        "kind = \"touchdown_contacts\"\nfrom_s = 0.305\nmax_count = 2",
        1.0,
        f,
    )
    .unwrap();
    // The contact held into the window counts once, then the one at 0.5 s.
    assert_eq!(later.measured, 2.0);
    assert!(later.passed);
}

#[test]
fn settles_measures_the_settling_time() {
    // Outside the 10 µm band until 0.25 s after the event at 0.2 s.
    let f = |t: f64| amb_x(if t < 0.45 { 50e-6 } else { 1e-6 });
    let text = |w: f64| {
        format!(
            "kind = \"settles\"\nsignal = \"amb_x\"\nafter_s = 0.2\nwithin_s = {w}\nband_m = 10e-6"
        )
    };
    let ok = eval(&text(0.3), 1.0, f).unwrap();
    assert!(ok.passed, "{}", ok.detail);
    assert!((ok.measured - 0.25).abs() < 1e-3, "{}", ok.measured);
    let late = eval(&text(0.2), 1.0, f).unwrap();
    assert!(!late.passed);
    let never = eval(&text(0.2), 1.0, |_| amb_x(50e-6)).unwrap();
    assert!(
        !never.passed && never.detail.contains("did not settle"),
        "{}",
        never.detail
    );
}

#[test]
fn current_peak_and_time_at_the_limit() {
    let f = |t: f64| Frame {
        coil_a: [
            if (0.5..0.6).contains(&t) { -3.0 } else { 1.0 },
            0.5,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        ..Frame::default()
    };
    let peak = eval("kind = \"coil_current_peak\"\nlimit_a = 2.5", 1.0, f).unwrap();
    assert_eq!(peak.measured, 3.0);
    assert!(!peak.passed);
    let y = eval(
        "kind = \"coil_current_peak\"\naxis = \"y\"\nlimit_a = 2.5",
        1.0,
        f,
    )
    .unwrap();
    assert!(y.passed && y.measured == 0.5);
    // By manifest name: the RK-4 rig's y axis is amb_y.
    let amb_y = eval(
        "kind = \"coil_current_peak\"\naxis = \"amb_y\"\nlimit_a = 2.5",
        1.0,
        f,
    )
    .unwrap();
    assert_eq!((amb_y.measured, amb_y.name.contains("amb_y")), (0.5, true));
    let s = spec("kind = \"coil_current_peak\"\naxis = \"amb2_x\"\nlimit_a = 2.5");
    let e = s
        .check_signal(&ctx(1.0).manifest, &["amb".into()])
        .unwrap_err();
    assert!(e.contains("amb2_x") && e.contains("amb_x, amb_y"), "{e}");
    let at = eval(
        "kind = \"time_at_current_limit\"\nmax_time_s = 0.05",
        1.0,
        f,
    )
    .unwrap();
    assert!((at.measured - 0.1).abs() < 1e-3, "{}", at.measured);
    assert!(!at.passed);
}

#[test]
fn summary_counters_and_latency_percentiles() {
    let late = eval(
        "kind = \"counter\"\ncounter = \"late_commands\"\nmax = 2",
        0.01,
        |_| Frame::default(),
    )
    .unwrap();
    assert!(!late.passed && late.measured == 3.0);
    let lat = eval(
        "kind = \"latency\"\nmetric = \"command_latency_ns\"\npercentile = \"p99\"\nlimit_ns = 50000",
        0.01,
        |_| Frame::default(),
    )
    .unwrap();
    assert!(lat.passed && lat.measured == 30000.0);
    // No samples: an error that says why, not a pass.
    let none = eval(
        "kind = \"latency\"\nmetric = \"controller_response_ns\"\npercentile = \"p99\"\nlimit_ns = 1",
        0.01,
        |_| Frame::default(),
    )
    .unwrap_err();
    assert!(none.contains("no samples"), "{none}");
}

#[test]
fn digest_and_stability_margin() {
    let same = eval(
        &format!(
            "kind = \"sensor_digest\"\nexpected = \"{}\"",
            "ab".repeat(32)
        ),
        0.01,
        |_| Frame::default(),
    )
    .unwrap();
    assert!(same.passed);
    let other = eval(
        &format!(
            "kind = \"sensor_digest\"\nexpected = \"{}\"",
            "cd".repeat(32)
        ),
        0.01,
        |_| Frame::default(),
    )
    .unwrap();
    assert!(!other.passed && other.detail.contains("--bless"));
    let e = eval("kind = \"stability_margin\"\nzone = \"B\"", 0.01, |_| {
        Frame::default()
    })
    .unwrap_err();
    assert!(e.contains("sine_sweep"), "{e}");
}

#[test]
fn stability_margin_reads_the_sensitivity_off_the_commands() {
    // A controller answering the injection w with c = (S − 1)·w (plus a constant, which whole
    // periods reject) makes (c + w)/w = S exactly: S = 0.5 is −6.02 dB (zone A), S = 4 is
    // 12.04 dB (zone C), which a zone-B check must refuse.
    let (f_hz, dwell_steps) = (25.0, 8_000u64);
    let plan = rotorhil_rt::sine_sweep::SinePlan::log_spaced(
        rotorhil_rt::lockstep::ChannelName::of("x"),
        0.1,
        f_hz,
        f_hz,
        1,
        dwell_steps,
        0,
    );
    let mut c = ctx(0.5);
    c.summary["events"] = serde_json::to_value(plan.events()).expect("events as JSON");
    let run = |text: &str, sensitivity: f64| {
        let s = spec(text);
        s.validate(0.5).expect("valid");
        let mut e = s.evaluator(&c).expect("evaluator");
        for k in 0..(0.5 / STEP_S) as u64 {
            let w = if k < dwell_steps {
                0.1 * (std::f64::consts::TAU * f_hz * STEP_S * k as f64).sin()
            } else {
                0.0
            };
            e.feed(&Frame {
                step: k,
                t_s: k as f64 * STEP_S,
                command_a: [
                    0.3 + (sensitivity - 1.0) * w,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
                injected_a: [w, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ..Frame::default()
            });
        }
        e.finish(&c).expect("measured")
    };
    let zone_b = "kind = \"stability_margin\"\naxis = \"x\"\nzone = \"B\"";
    let good = run(zone_b, 0.5);
    assert!(good.passed, "{good:?}");
    assert!(
        (good.measured - 20.0 * 0.5f64.log10()).abs() < 1e-6,
        "{}",
        good.measured
    );
    assert!(good.detail.contains("zone A"), "{}", good.detail);
    let bad = run(zone_b, 4.0);
    assert!(!bad.passed, "{bad:?}");
    assert!(
        (bad.measured - 20.0 * 4.0f64.log10()).abs() < 1e-6,
        "{}",
        bad.measured
    );
    assert!(bad.detail.contains("zone C"), "{}", bad.detail);
    let by_db = run(
        "kind = \"stability_margin\"\naxis = \"x\"\nlimit_db = 12.5",
        4.0,
    );
    assert!(by_db.passed, "{by_db:?}");
}
