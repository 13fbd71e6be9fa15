//! The Python client over real iceoryx2 shared memory: `rotorhild` in lockstep with an
//! external controller, and `tools/python-client/pd_controller.py` (the wheel
//! `iceoryx2==0.10.0`) closing the loop. It must answer every step and levitate the rotor.
//!
//! Without the wheel the test is skipped, unless `CI` is set: CI must have it
//! (`python3 -m pip install iceoryx2==0.10.0`). `ROTORHIL_PYTHON` picks the interpreter
//! (default `python3`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use rotorhil_plant::rig::Rig;

const STEPS: u64 = 20_000;

fn python() -> String {
    std::env::var("ROTORHIL_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `rotorhild` is built beside `rotorhil-ctrl` by `cargo test --workspace` (another package's
/// binary: cargo gives no variable for it), as in `iceoryx2_e2e.rs`.
fn daemon_bin() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_BIN_EXE_rotorhil-ctrl")).with_file_name("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: run the workspace's tests (cargo test --workspace), or cargo build -p rotorhild",
        p.display()
    );
    p
}

/// Whether the Python interpreter has the iceoryx2 wheel of the daemon's version; the
/// reason when not.
fn python_iceoryx2() -> Result<(), String> {
    let check = "import importlib.metadata as m, iceoryx2; v = m.version('iceoryx2'); \
                 assert v == '0.10.0', 'iceoryx2 ' + v + ' is installed, not 0.10.0'";
    match Command::new(python()).args(["-c", check]).output() {
        Err(e) => Err(format!("cannot run {}: {e}", python())),
        Ok(out) if out.status.success() => Ok(()),
        // The last line of a traceback is the error.
        Ok(out) => Err(String::from_utf8_lossy(&out.stderr)
            .lines()
            .rfind(|l| !l.trim().is_empty())
            .unwrap_or("the import failed")
            .trim()
            .to_owned()),
    }
}

/// True (after saying so) when the wheel is missing and the test must skip; under CI a
/// missing wheel fails the test instead.
fn wheel_missing() -> bool {
    let Err(why) = python_iceoryx2() else {
        return false;
    };
    assert!(
        std::env::var_os("CI").is_none(),
        "python iceoryx2 0.10.0 is not installed, and CI must run this test \
         (python3 -m pip install iceoryx2==0.10.0): {why}"
    );
    eprintln!("skipped: python iceoryx2 0.10.0 not installed ({why})");
    true
}

/// Waits for `child` up to `deadline`, killing it when the time is up.
fn wait_until(child: &mut Child, deadline: Instant, what: &str) -> ExitStatus {
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish in time: killed");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_python_pd_controller_levitates_the_rotor_in_lockstep() {
    if wheel_missing() {
        return;
    }
    levitates(None, "rk4");
}

/// The same controller, unchanged, on the second built-in rig (two AMBs, four axes, six
/// sensors): it reads the manifest, so nothing in it names the thesis rig's channels.
#[test]
fn the_python_pd_controller_levitates_the_two_amb_rig_unchanged() {
    if wheel_missing() {
        return;
    }
    let rig = repo_root().join("config/rk4-two-amb.toml");
    levitates(Some(&rig), "2amb");
}

/// Runs `pd_controller.py` against a lockstep daemon of `rig_file` (None: the built-in rig)
/// and checks every step was answered in time and the rotor stayed levitated at every AMB.
fn levitates(rig_file: Option<&std::path::Path>, tag: &str) {
    let rig = Rig::builtin_or_load(rig_file).expect("the rig");
    let clearance_m = rig
        .spec
        .touchdown
        .iter()
        .map(|t| t.radial_clearance_m)
        .fold(f64::INFINITY, f64::min);
    let max_current_a = rig.max_control_current_a();
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let axis_sensors: Vec<String> = manifest
        .axes()
        .iter()
        .map(|a| {
            rotorhil_protocol::v2::name_str(&manifest.sensors()[usize::from(a.sensor)].name)
                .to_owned()
        })
        .collect();

    let dir =
        std::env::temp_dir().join(format!("rotorhil-python-e2e-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let prefix = format!("rhtest{}py{tag}", std::process::id());
    let summary_path = dir.join("summary.json");

    let mut daemon = Command::new(daemon_bin());
    if let Some(f) = rig_file {
        daemon.arg("--config").arg(f);
    }
    let mut daemon = daemon
        .args(["--mode", "lockstep", "--controller", "external"])
        .args(["--transport", "iceoryx2", "--steps", &STEPS.to_string()])
        .args(["--quiet", "--iceoryx2-prefix", &prefix, "--control-socket"])
        .arg(dir.join("ctl.sock"))
        .arg("--summary-json")
        .arg(&summary_path)
        .stdout(Stdio::null())
        .spawn()
        .expect("rotorhild starts");
    let controller = Command::new(python())
        .arg(repo_root().join("tools/python-client/pd_controller.py"))
        .args(["--rig", &rig.spec.rig.name, "--prefix", &prefix])
        // The step and the current limits come from the daemon's manifest.
        .args(["--timeout", "20"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn();
    let mut controller = match controller {
        Ok(c) => c,
        Err(e) => {
            let _ = daemon.kill();
            let _ = daemon.wait();
            panic!("{} does not start: {e}", python());
        }
    };

    // 20 000 steps take about a second; the bound only keeps a hang from stalling the suite.
    let deadline = Instant::now() + Duration::from_secs(120);
    let controller_status = wait_until(&mut controller, deadline, "pd_controller.py");
    let err = {
        use std::io::Read;
        let mut s = String::new();
        controller
            .stderr
            .take()
            .expect("piped")
            .read_to_string(&mut s)
            .expect("stderr");
        s
    };
    eprint!("{err}");
    let daemon_status = wait_until(&mut daemon, deadline, "rotorhild");
    assert!(daemon_status.success(), "rotorhild failed: {daemon_status}");
    assert!(
        controller_status.success(),
        "pd_controller.py failed: {err}"
    );
    assert!(
        err.contains(&format!(
            "answered {STEPS} frames (0 gaps, 0 of a wrong version, 0 skipped behind real time, 0 new runs, 0 in touchdown contact)"
        )),
        "{err}"
    );
    assert!(err.contains("final frame seen"), "{err}");

    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary_path).expect("summary"))
            .expect("JSON");
    std::fs::remove_dir_all(&dir).ok();
    let n = |v: &serde_json::Value| {
        v.as_u64()
            .unwrap_or_else(|| panic!("not a count: {v} in {s}"))
    };
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));

    // Every step ran, each with its answer in time and none rejected.
    assert_eq!(n(&s["steps"]), STEPS, "{s}");
    assert_eq!(n(&s["sensors"]["frames"]), STEPS, "{s}");
    assert_eq!(n(&s["late_commands"]), 0, "{s}");
    assert_eq!(n(&s["safe_action_steps"]), 0, "{s}");
    let t = &s["transport"];
    assert_eq!(n(&t["wait_timeouts"]), 0, "{t}");
    assert_eq!(n(&t["wrong_version"]), 0, "{t}");
    assert_eq!(n(&t["publish_failures"]), 0, "{t}");
    // The answer to the last frame may arrive after the daemon has stopped listening.
    let received = n(&t["commands_received"]);
    assert!((STEPS - 1..=STEPS).contains(&received), "{t}");
    let r = &s["rejected_commands"];
    for kind in [
        "not_finite",
        "out_of_range",
        "future_step",
        "stale_step",
        "axis_count",
        "protocol_version",
    ] {
        assert_eq!(n(&r[kind]), 0, "{kind}: {r}");
    }

    // Levitated: never on the touchdown bearing, and the AMB sensor well inside its clearance
    // (the peak is the first drop under gravity, before the integral term has lifted the
    // rotor; the plain PD would sit ~128 µm low, an rms of ~129 µm).
    assert_eq!(n(&s["touchdown_contacts"]), 0, "{s}");
    assert!(!axis_sensors.is_empty());
    for axis in &axis_sensors {
        let c = &s["sensors"]["channels"][axis.as_str()];
        let (peak, rms) = (f(&c["max_abs_m"]), f(&c["rms_m"]));
        eprintln!(
            "{axis}: peak {:.1} µm, rms {:.1} µm (clearance {:.0} µm)",
            peak * 1e6,
            rms * 1e6,
            clearance_m * 1e6
        );
        assert!(peak < 0.8 * clearance_m, "{axis} peak {peak} m: {c}");
        assert!(rms < 0.25 * clearance_m, "{axis} rms {rms} m: {c}");
    }
    let peak_current = f(&s["peak_coil_current_a"]);
    assert!(peak_current <= max_current_a, "{peak_current} A");
}

/// Specs for the parser comparison: every mode, every error, and edge cases of case, blanks,
/// units, signs and overflow.
const WAIT_SPECS: [&str; 24] = [
    "block",
    "spin",
    "hybrid",
    "HYBRID",
    " spin ",
    "hybrid:50us",
    "hybrid: 7 us",
    "hybrid:1µs",
    "hybrid:1000000us",
    "hybrid:+5us",
    "Hybrid:20US",
    "",
    "busy",
    "blocking",
    "hybrid50us",
    "spin:5us",
    "hybrid:",
    "hybrid:50",
    "hybrid:5ms",
    "hybrid:us",
    "hybrid:-5us",
    "hybrid:2.5us",
    "hybrid:0us",
    "hybrid:99999999999999999999us",
];

#[test]
fn the_python_wait_parser_agrees_with_the_rust_one() {
    if wheel_missing() {
        return;
    }
    let script = "import sys, json\n\
                  sys.path.insert(0, sys.argv[1])\n\
                  import rotorhil_client as rh\n\
                  for spec in json.loads(sys.argv[2]):\n\
                  \x20   try:\n\
                  \x20       print('ok ' + str(rh.parse_wait(spec)))\n\
                  \x20   except ValueError as e:\n\
                  \x20       print('err ' + str(e))\n";
    let out = Command::new(python())
        .args(["-c", script])
        .arg(repo_root().join("tools/python-client"))
        .arg(serde_json::to_string(&WAIT_SPECS).expect("JSON"))
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("UTF-8");
    let python: Vec<&str> = text.lines().collect();
    assert_eq!(python.len(), WAIT_SPECS.len(), "{text}");
    for (spec, py) in WAIT_SPECS.iter().zip(python) {
        let rust = match rotorhil_iceoryx2::WaitMode::parse(spec) {
            Ok(m) => format!("ok {m}"),
            Err(e) => format!("err {e}"),
        };
        assert_eq!(py, rust, "spec {spec:?}");
    }
}

/// The Python client's own unit tests (`tools/python-client/test_client.py`: the exact bytes
/// of a command, loans not leaked, the frame order rules, every wait mode's timeout, the fast
/// PD against the reference one), against an in-process stand-in for the daemon.
#[test]
fn the_python_clients_unit_tests_pass() {
    if wheel_missing() {
        return;
    }
    let dir = repo_root().join("tools/python-client");
    let out = Command::new(python())
        .current_dir(&dir)
        .args(["-m", "unittest", "-v", "test_client"])
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}/test_client.py failed:\n{}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}
