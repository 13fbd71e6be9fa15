//! `--discrete` on `rotorhil modes`, `campbell` and `bode`: every report says which loop it
//! shows, `campbell --json` carries a damping ratio beside every branch point, and the
//! discrete loop of the default rig has less first-mode damping than the continuous model.

use std::process::{Command, Output};

fn rotorhil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(args)
        .output()
        .expect("runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = rotorhil(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn text(args: &[&str]) -> String {
    let out = rotorhil(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn modes_json_says_which_loop() {
    let c = json(&["modes", "--closed-loop", "B", "--json"]);
    assert_eq!(c["loop"]["kind"], "continuous");
    assert!(c["loop"]["description"]
        .as_str()
        .expect("description")
        .contains("no sampling"));
    assert!(c["loop"].get("step_ns").is_none());
    let d = json(&["modes", "--closed-loop", "B", "--discrete", "--json"]);
    assert_eq!(d["loop"]["kind"], "discrete");
    assert_eq!(d["loop"]["step_ns"], 50_000);
    assert_eq!(d["loop"]["input_delay_steps"], 1);
    assert_eq!(d["loop"]["nyquist_hz"], 10_000.0);
    for m in d["modes"].as_array().expect("modes") {
        for key in [
            "frequency_hz",
            "damping_ratio",
            "z_re",
            "z_im",
            "z_magnitude",
        ] {
            assert!(m[key].is_f64(), "{key} in {m}");
        }
        assert!(m["frequency_hz"].as_f64().unwrap() <= 10_000.0, "{m}");
        // The closed loop is stable: every pole inside the unit circle.
        assert!(m["z_magnitude"].as_f64().unwrap() < 1.0, "{m}");
    }
    let d2 = json(&[
        "modes",
        "--closed-loop",
        "B",
        "--discrete",
        "--input-delay-steps",
        "2",
        "--json",
    ]);
    assert_eq!(d2["loop"]["input_delay_steps"], 2);
    // One more step of delay costs the first mode more damping.
    let first = |v: &serde_json::Value| {
        v["compared_with_continuous"][0]["discrete"]["damping_ratio"]
            .as_f64()
            .expect("ζ")
    };
    assert!(first(&d2) < first(&d), "{} vs {}", first(&d2), first(&d));
}

#[test]
fn text_reports_say_which_loop() {
    for args in [
        &["modes", "--closed-loop", "A"][..],
        &["campbell", "--closed-loop", "A", "--points", "4"],
        &["bode", "--closed-loop", "A", "--points", "20"],
    ] {
        let c = text(args);
        assert!(c.contains("loop: continuous (ideal controller"), "{c}");
        let mut with = args.to_vec();
        with.push("--discrete");
        let d = text(&with);
        assert!(
            d.contains("loop: discrete, ZOH at 50 µs, input delay 1 step"),
            "{d}"
        );
    }
    let open = text(&["modes"]);
    assert!(open.contains("loop: continuous (no controller)"), "{open}");
    let s = text(&["bode", "--closed-loop", "B", "--sensitivity", "--discrete"]);
    assert!(s.contains("loop: discrete"), "{s}");
    assert!(s.contains("model, discrete loop"), "{s}");
}

#[test]
fn discrete_needs_a_closed_loop_and_a_supported_delay() {
    let out = rotorhil(&["modes", "--discrete"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--closed-loop"));
    let out = rotorhil(&[
        "modes",
        "--closed-loop",
        "B",
        "--discrete",
        "--input-delay-steps",
        "65",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--input-delay-steps 65"));
}

/// Every branch point has a damping ratio (a number where the frequency is one, null where
/// the branch has no mode at that speed), within the diagram's filter |ζ| ≤ 0.5.
fn check_damping(v: &serde_json::Value) {
    let n = v["speeds_rpm"].as_array().expect("speeds").len();
    for dir in ["forward", "backward"] {
        let f = v[format!("{dir}_hz")].as_array().expect("branches");
        let z = v[format!("{dir}_damping_ratio")]
            .as_array()
            .expect("damping");
        assert_eq!(f.len(), z.len(), "{dir}");
        assert!(!f.is_empty(), "{dir}");
        for (fb, zb) in f.iter().zip(z) {
            let (fb, zb) = (fb.as_array().unwrap(), zb.as_array().unwrap());
            assert_eq!((fb.len(), zb.len()), (n, n));
            for (fi, zi) in fb.iter().zip(zb) {
                assert_eq!(fi.is_f64(), zi.is_f64(), "{fi} {zi}");
                if let Some(z) = zi.as_f64() {
                    assert!(z.abs() <= 0.5, "{z}");
                }
            }
        }
    }
}

#[test]
fn campbell_json_carries_the_loop_and_every_damping_ratio() {
    let c = json(&["campbell", "--closed-loop", "B", "--points", "6", "--json"]);
    assert_eq!(c["loop"]["kind"], "continuous");
    check_damping(&c);
    // The existing fields are still there.
    assert!(!c["critical_speeds"]
        .as_array()
        .expect("criticals")
        .is_empty());
    let d = json(&[
        "campbell",
        "--closed-loop",
        "B",
        "--points",
        "6",
        "--discrete",
        "--json",
    ]);
    assert_eq!(d["loop"]["kind"], "discrete");
    check_damping(&d);
    // The lowest forward branch is less damped in the discrete loop at every speed.
    let (zc, zd) = (
        &c["forward_damping_ratio"][0],
        &d["forward_damping_ratio"][0],
    );
    for i in 0..6 {
        let (zc, zd) = (zc[i].as_f64().unwrap(), zd[i].as_f64().unwrap());
        assert!(zd < zc, "point {i}: discrete ζ {zd}, continuous {zc}");
    }
}

#[test]
fn modes_discrete_reports_the_damping_lost_to_sampling_and_delay() {
    for name in ["A", "B"] {
        for rpm in ["0", "2000"] {
            let d = json(&[
                "modes",
                "--closed-loop",
                name,
                "--discrete",
                "--speed-rpm",
                rpm,
                "--json",
            ]);
            let first = &d["compared_with_continuous"][0];
            let (zc, zd) = (
                first["continuous"]["damping_ratio"].as_f64().expect("ζ"),
                first["discrete"]["damping_ratio"].as_f64().expect("ζ"),
            );
            let change = first["damping_change_percent"].as_f64().expect("%");
            eprintln!(
                "{name} at {rpm} rpm: continuous {:.4} Hz ζ {zc:.5}, discrete {:.4} Hz ζ {zd:.5} ({change:+.2} %)",
                first["continuous"]["frequency_hz"].as_f64().unwrap(),
                first["discrete"]["frequency_hz"].as_f64().unwrap(),
            );
            assert!(zd < zc, "{name} {rpm}: {zd} vs {zc}");
            assert!((change - 100.0 * (zd - zc) / zc).abs() < 1e-9);
            assert!(change < -1.0, "{name} {rpm}: {change} %");
        }
    }
    let t = text(&["modes", "--closed-loop", "B", "--discrete"]);
    assert!(t.contains("discrete against continuous"), "{t}");
}
