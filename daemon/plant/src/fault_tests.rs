//! Tests of [`super`]: the fault shapes, their checks and clears.

use super::*;

fn rk4() -> crate::rig::Rig {
    crate::rig::Rig::builtin().expect("rig")
}

fn limits() -> FaultLimits {
    FaultLimits {
        station_count: 30,
        nyquist_hz: 10_000.0,
        current_limit_a: 3.0,
        adc_range_m: 1e-3,
        max_force_n: 3000.0,
        max_unbalance_kg_m: 1.18e-4,
        step_s: 50e-6,
        names: FaultNames::of(&crate::manifest::manifest(&rk4())),
    }
}

#[test]
fn sensor_and_coil_faults_name_any_rig_s_channels_and_resolve_to_its_indices() {
    let two = crate::rig::Rig::builtin_two_amb().expect("rig");
    let l2 = FaultLimits::from_rig(&two, 1e-4);
    let mut f =
        Fault::from_args("sensor_offset", &["channel=amb2_y", "offset_m=1e-5"]).expect("args");
    f.resolve(&l2)
        .expect("amb2_y is a channel of the two-AMB rig");
    assert_eq!(f.channel().and_then(|c| c.index()), Some(3));
    let mut coil = Fault::from_args("coil_open", &["axis=amb2_x", "coil=negative"]).expect("args");
    coil.resolve(&l2).expect("amb2_x is an axis");
    assert_eq!(coil.target().axis.and_then(|a| a.index()), Some(2));
    // Printed as typed, with no index.
    assert_eq!(
        serde_json::to_string(&coil).expect("json"),
        r#"{"fault":"coil_open","axis":"amb2_x","coil":"negative"}"#
    );
    // The thesis rig's names are not the two-AMB rig's: refused, listing the rig's.
    let mut bad = Fault::SensorStuck {
        channel: ChannelName::of("amb_x"),
    };
    let e = bad.resolve(&l2).unwrap_err();
    assert!(
        e.contains("sensor_stuck")
            && e.contains("\"amb_x\"")
            && e.contains("amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y"),
        "{e}"
    );
    assert_eq!(bad.validate(&l2), Err(e));
    let x = Fault::CoilOpen {
        axis: ChannelName::of("x"),
        coil: Coil::Positive,
    };
    let e = x.validate(&l2).unwrap_err();
    assert!(
        e.contains("\"x\"") && e.contains("amb1_x, amb1_y, amb2_x, amb2_y"),
        "{e}"
    );
    // On the thesis rig x and y stay the axes' names, beside amb_x and amb_y.
    let mut x = x;
    x.resolve(&limits()).expect("x on the thesis rig");
    assert_eq!(x.target().axis.and_then(|a| a.index()), Some(0));
    assert!(Fault::PowerLoss {}.validate(&l2).is_ok());
}

#[test]
fn json_toml_and_args_give_the_same_fault() {
    let json: Fault =
        serde_json::from_str(r#"{"fault":"sensor_offset","channel":"amb_x","offset_m":2e-5}"#)
            .expect("json");
    let toml: Fault =
        toml::from_str("fault = \"sensor_offset\"\nchannel = \"amb_x\"\noffset_m = 2e-5\n")
            .expect("toml");
    let args =
        Fault::from_args("sensor_offset", &["channel=amb_x", "offset_m=2e-5"]).expect("args");
    assert_eq!(json, toml);
    assert_eq!(json, args);
    assert_eq!(
        Fault::from_args("power_loss", &[]).expect("no params"),
        Fault::PowerLoss {}
    );
    assert_eq!(
        Fault::from_args("sensor_delay", &["channel=disk_y", "delay_steps=3"]),
        Ok(Fault::SensorDelay {
            channel: ChannelName::of("disk_y"),
            delay_steps: 3
        })
    );
}

#[test]
fn bad_requests_name_what_is_wrong() {
    // A name is the rig's to know: it is refused when checked against one.
    let f = Fault::from_args("sensor_stuck", &["channel=amb_z"]).expect("a name");
    let e = f.validate(&limits()).unwrap_err();
    assert!(
        e.contains("amb_z") && e.contains("amb_x, amb_y, disk_x, disk_y"),
        "{e}"
    );
    let e = Fault::from_args("sensor_stuck", &["channel=3"]).unwrap_err();
    assert!(e.contains("channel") || e.contains("string"), "{e}");
    let e = Fault::from_args("sensor_warp", &[]).unwrap_err();
    assert!(e.contains("sensor_warp"), "{e}");
    let e = Fault::from_args("sensor_offset", &["channel=amb_x"]).unwrap_err();
    assert!(e.contains("offset_m"), "{e}");
    let e = Fault::from_args("sensor_offset", &["channel=amb_x", "offset_m=NaN"]).unwrap_err();
    assert!(e.contains("NaN"), "{e}");
    let e = Fault::from_args("power_loss", &["extra=1"]).unwrap_err();
    assert!(e.contains("extra"), "{e}");
    let l = limits();
    let bw = Fault::AmplifierBandwidth {
        bandwidth_hz: 10_000.0,
    };
    assert!(bw.validate(&l).unwrap_err().contains("Nyquist"));
    let f = Fault::ForceStep {
        station: 31,
        force_x_n: 1.0,
        force_y_n: 0.0,
    };
    assert!(f.validate(&l).unwrap_err().contains("station = 31"));
    let f = Fault::SensorOffset {
        channel: ChannelName::of("amb_x"),
        offset_m: f64::INFINITY,
    };
    assert!(f.validate(&l).unwrap_err().contains("offset_m = inf"));
    assert!(Fault::DropFrames { fraction: 1.5 }.validate(&l).is_err());
    assert!(Fault::CurrentLimit { limit_a: 4.0 }.validate(&l).is_err());
    assert!(Fault::CurrentLimit { limit_a: 1.0 }.validate(&l).is_ok());
}

#[test]
fn clears_name_their_target() {
    let t = FaultTarget::from_args("sensor_stuck", &["channel=amb_x"]).expect("target");
    let stuck_x = Fault::SensorStuck {
        channel: ChannelName::of("amb_x"),
    };
    let stuck_y = Fault::SensorStuck {
        channel: ChannelName::of("amb_y"),
    };
    assert!(t.matches(&stuck_x) && !t.matches(&stuck_y));
    assert!(FaultTarget::ALL.matches(&stuck_y));
    assert!(FaultTarget::from_args("sensor_stuck", &[]).is_err());
    assert!(FaultTarget::from_args("power_loss", &["channel=amb_x"]).is_err());
    let coil = FaultTarget::from_args("coil_open", &[]).expect("both axes");
    assert!(coil.matches(&Fault::CoilOpen {
        axis: ChannelName::of("y"),
        coil: Coil::Negative
    }));
    // A clear by the manifest name covers a fault by the thesis alias, once both are resolved.
    let names = limits().names;
    let mut by_name = FaultTarget::from_args("coil_open", &["axis=amb_y"]).expect("target");
    let mut by_alias = Fault::CoilOpen {
        axis: ChannelName::of("y"),
        coil: Coil::Negative,
    };
    assert!(!by_name.matches(&by_alias));
    by_name.resolve(&names).expect("amb_y");
    assert!(by_alias.resolve_quietly(&names));
    assert!(by_name.matches(&by_alias) && by_name.same_target(&by_alias.target()));
    let mut bad = FaultTarget::from_args("sensor_gain", &["channel=amb2_x"]).expect("target");
    let e = bad.resolve(&names).unwrap_err();
    assert!(
        e.contains("clear-fault sensor_gain") && e.contains("amb2_x"),
        "{e}"
    );
    assert!(!bad.resolve_quietly(&names));
    assert_eq!(stuck_x.target().fault, FaultKind::SensorStuck);
    assert_eq!(kind_name(FaultKind::DuplicateFrames), "duplicate_frames");
}
