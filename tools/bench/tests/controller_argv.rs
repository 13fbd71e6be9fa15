//! The external controller's command line gets the case's prefix or interface, its rig and
//! the scenario's built-in controller.

use std::path::{Path, PathBuf};

use rotorhil_bench::run::{controller_argv, CaseRig, ControllerCase};
use rotorhil_bench::scenario::Transport;

fn v(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn builtin() -> CaseRig {
    CaseRig {
        name: "rk4".into(),
        file: None,
    }
}

fn case<'a>(
    transport: &'a Transport,
    rig: &'a CaseRig,
    controller: Option<&'a str>,
) -> ControllerCase<'a> {
    ControllerCase {
        transport,
        prefix: "p1",
        dir: Path::new("/tmp/case"),
        rig,
        controller,
    }
}

#[test]
fn rotorhil_ctrl_gets_the_prefix_or_the_interface_appended() {
    let rig = builtin();
    assert_eq!(
        controller_argv(
            &v(&["rotorhil-ctrl", "--controller", "B"]),
            &case(&Transport::Iceoryx2, &rig, Some("B"))
        ),
        Ok(v(&[
            "rotorhil-ctrl",
            "--controller",
            "B",
            "--iceoryx2-prefix",
            "p1"
        ]))
    );
    assert_eq!(
        controller_argv(
            &v(&["rotorhil-ctrl"]),
            &case(&Transport::SocketCan("socketcan:vcan0".into()), &rig, None)
        ),
        Ok(v(&["rotorhil-ctrl", "--transport", "can:vcan0"]))
    );
}

#[test]
fn placeholders_are_substituted_and_nothing_appended() {
    let rig = builtin();
    let mut c = case(&Transport::Iceoryx2, &rig, Some("B"));
    c.prefix = "p2";
    assert_eq!(
        controller_argv(&v(&["./firmware", "{prefix}", "{case_dir}/x"]), &c),
        Ok(v(&["./firmware", "p2", "/tmp/case/x"]))
    );
}

#[test]
fn the_case_s_rig_and_controller_reach_the_external_controller() {
    let rig = CaseRig {
        name: "rk4-two-amb".into(),
        file: Some(PathBuf::from("/cfg/rk4-two-amb.toml")),
    };
    let t = Transport::Iceoryx2;
    // The C firmware's argv: prefix, wait mode, rig name, controller name.
    assert_eq!(
        controller_argv(
            &v(&["./firmware", "{prefix}", "hybrid", "{rig}", "{controller}"]),
            &case(&t, &rig, Some("B2"))
        ),
        Ok(v(&["./firmware", "p1", "hybrid", "rk4-two-amb", "B2"]))
    );
    // rotorhil-ctrl: the rig file and the controller appended when the command gives neither.
    assert_eq!(
        controller_argv(&v(&["rotorhil-ctrl"]), &case(&t, &rig, Some("B2"))),
        Ok(v(&[
            "rotorhil-ctrl",
            "--iceoryx2-prefix",
            "p1",
            "--config",
            "/cfg/rk4-two-amb.toml",
            "--controller",
            "B2"
        ]))
    );
    assert_eq!(
        controller_argv(
            &v(&[
                "rotorhil-ctrl",
                "--controller",
                "{controller}",
                "--config=/other.toml"
            ]),
            &case(&t, &rig, Some("B2"))
        ),
        Ok(v(&[
            "rotorhil-ctrl",
            "--controller",
            "B2",
            "--config=/other.toml",
            "--iceoryx2-prefix",
            "p1"
        ]))
    );
    // No built-in controller to stand for: refused, naming the command.
    let e = controller_argv(&v(&["./fw", "{controller}"]), &case(&t, &rig, None)).unwrap_err();
    assert!(
        e.contains("./fw {controller}") && e.contains("internal:B2"),
        "{e}"
    );
}
