//! A keyframe ([`Keyframe`]) to and from its protobuf message (`rotorhil.Keyframe`), bit for
//! bit: every double is written (the floating-point fields are `optional`), the generators'
//! positions are whole, and faults and clear targets are their JSON form.

use rotorhil_plant::keyframe::{FaultsKeyframe, PlantKeyframe, RngPosition};
use rotorhil_plant::plant::{Sample, SpeedRamp};
use rotorhil_plant::plant_faults::ActiveFault;
use rotorhil_plant::unbalance::Unbalance;
use rotorhil_rt::command_check::Rejections;
use rotorhil_rt::keyframe::{
    AnswerKeyframe, AnswerKind, AppliedKeyframe, AxisKeyframe, CommandDropKeyframe, FrameKeyframe,
    FreezeKeyframe, InjectedKeyframe, InjectionKeyframe, Keyframe, LinkKeyframe, PendingClear,
    SinkKeyframe,
};
use rotorhil_rt::link_faults::FaultCounters;
use rotorhil_schema::pb;
use rotorhil_schema::pb::keyframe as k;

fn rng_to_pb(r: &RngPosition) -> k::RngPosition {
    k::RngPosition {
        seed: r.seed.to_vec(),
        stream: r.stream,
        word_pos_low: r.word_pos as u64,
        word_pos_high: (r.word_pos >> 64) as u64,
    }
}

fn samples_to_pb(s: &[Sample]) -> k::Samples {
    k::Samples {
        code: s.iter().map(|s| s.code).collect(),
        value_m: s.iter().map(|s| s.value_m).collect(),
    }
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("a fault serialises")
}

fn plant_to_pb(p: &PlantKeyframe) -> k::Plant {
    let f = &p.faults;
    k::Plant {
        step: p.step,
        x: p.x.clone(),
        speed_rad_per_s: Some(p.speed_rad_per_s),
        angle_rad: Some(p.angle_rad),
        ramp: p.ramp.map(|r| k::SpeedRamp {
            target_rad_per_s: Some(r.target_rad_per_s),
            accel_rad_per_s2: Some(r.accel_rad_per_s2),
        }),
        amb_enabled: p.amb_enabled,
        unbalance_kg_m: Some(p.unbalance.magnitude_kg_m),
        unbalance_phase_rad: Some(p.unbalance.phase_rad),
        touchdown_contacts: p.touchdown_contacts,
        in_contact: p.in_contact,
        noise_rng: Some(rng_to_pb(&p.noise_rng)),
        faults: Some(k::Faults {
            active: f
                .active
                .iter()
                .map(|a| k::ActiveFault {
                    fault_json: json(&a.fault),
                    since_step: a.since_step,
                })
                .collect(),
            last_output: Some(samples_to_pb(&f.last_output)),
            stuck_at: Some(samples_to_pb(&f.stuck_at)),
            history: f.history.iter().map(|h| samples_to_pb(h)).collect(),
            head: f.head,
            filled: f.filled,
            noise_rng: Some(rng_to_pb(&f.noise_rng)),
            desired_current_a: f.desired_current_a.clone(),
        }),
    }
}

fn link_to_pb(l: &LinkKeyframe) -> k::LinkFaults {
    let (freeze, frozen_frame, frozen_sim_time_ns) = match &l.freeze {
        FreezeKeyframe::Off => (k::Freeze::Off, None, 0),
        FreezeKeyframe::Armed => (k::Freeze::Armed, None, 0),
        FreezeKeyframe::On { frame } => {
            let mut m = pb::SensorFrame::default();
            // Through the frame, as a recording writes it (the same fields).
            if let Ok(f) = frame.to_frame() {
                rotorhil_schema::frame_to_pb(&f, &mut m);
            }
            (k::Freeze::On, Some(m), frame.sim_time_ns)
        }
    };
    let c = &l.counters;
    k::LinkFaults {
        drop_frames: l.drop_frames,
        drop_commands: l.drop_commands.map(|d| k::CommandDrop {
            fraction: Some(d.fraction),
            from_step: d.from_step,
            until_step: d.until_step,
        }),
        duplicate_frames: l.duplicate_frames,
        extra_delay_steps: l.extra_delay_steps,
        freeze: freeze as i32,
        frozen_frame,
        frozen_sim_time_ns,
        rng: Some(rng_to_pb(&l.rng)),
        counters: Some(k::FaultCounters {
            applied: c.applied,
            cleared: c.cleared,
            refused: c.refused,
            dropped_frames: c.dropped_frames,
            dropped_commands: c.dropped_commands,
            duplicated_frames: c.duplicated_frames,
            frozen_steps: c.frozen_steps,
        }),
    }
}

fn sink_to_pb(s: &SinkKeyframe) -> k::Sink {
    let r = &s.rejections;
    k::Sink {
        delay: s.delay,
        stride: s.stride,
        published: s.published,
        answers: s
            .answers
            .iter()
            .map(|a| k::Answer {
                step: a.step,
                kind: match a.kind {
                    AnswerKind::Invalid => k::AnswerKind::AnswerInvalid,
                    AnswerKind::Valid => k::AnswerKind::AnswerValid,
                    AnswerKind::FrameDropped => k::AnswerKind::AnswerFrameDropped,
                    AnswerKind::CommandDropped => k::AnswerKind::AnswerCommandDropped,
                } as i32,
                current_a: a.current_a.clone(),
            })
            .collect(),
        last_good_a: s.last_good_a.clone(),
        last_good_step: s.last_good_step,
        rejections: Some(k::Rejections {
            not_finite: r.not_finite,
            out_of_range: r.out_of_range,
            future_step: r.future_step,
            stale_step: r.stale_step,
            duplicate_step: r.duplicate_step,
        }),
        late: s.late,
        missing_in_a_row: s.missing_in_a_row,
        safe_action_steps: s.safe_action_steps,
        accepted: s.accepted,
        newest_answered: s.newest_answered,
        applied: s.applied.map(|a| k::Applied {
            at_step: a.at_step,
            answered_step: a.answered_step,
        }),
        link: Some(link_to_pb(&s.link)),
    }
}

/// The message of `kf`.
pub(crate) fn keyframe_to_pb(kf: &Keyframe) -> pb::Keyframe {
    pb::Keyframe {
        version: kf.version,
        step: kf.step,
        plant: Some(plant_to_pb(&kf.plant)),
        sink: Some(sink_to_pb(&kf.sink)),
        injection: kf.injection.map(|i| k::Injection {
            axis: i.axis,
            amplitude_a: Some(i.amplitude_a),
            radians_per_step: Some(i.radians_per_step),
            start_step: i.start_step,
        }),
        pending_clears: kf
            .pending_clears
            .iter()
            .map(|c| k::PendingClear {
                step: c.step,
                target_json: json(&c.target),
            })
            .collect(),
        last_command_a: kf.last_command_a.clone(),
        last_injection_axis: kf.last_injection.axis,
        last_injection_a: Some(kf.last_injection.current_a),
        steps: kf.steps,
        unlogged_events: kf.unlogged_events,
        controller: kf.controller.as_ref().map(|axes| k::Controller {
            axes: axes
                .iter()
                .map(|a| k::AxisController {
                    lowpass: a.lowpass.to_vec(),
                    rate: a.rate.to_vec(),
                    notch: a.notch.to_vec(),
                    integral: Some(a.integral),
                    lowpass_prev: Some(a.lowpass_prev),
                    output_a: Some(a.output_a),
                    rejected: a.rejected,
                })
                .collect(),
        }),
    }
}

/// A required part of the message, or an error naming it.
fn need<T>(v: Option<T>, what: &str) -> Result<T, String> {
    v.ok_or_else(|| format!("the keyframe has no {what}"))
}

fn rng_from_pb(r: Option<&k::RngPosition>, what: &str) -> Result<RngPosition, String> {
    let r = need(r, what)?;
    let seed: [u8; 32] = r
        .seed
        .as_slice()
        .try_into()
        .map_err(|_| format!("the {what}'s seed has {} bytes, not 32", r.seed.len()))?;
    Ok(RngPosition {
        seed,
        stream: r.stream,
        word_pos: u128::from(r.word_pos_low) | (u128::from(r.word_pos_high) << 64),
    })
}

fn samples_from_pb(s: Option<&k::Samples>, what: &str) -> Result<Vec<Sample>, String> {
    let s = need(s, what)?;
    if s.code.len() != s.value_m.len() {
        return Err(format!(
            "{what}: {} codes and {} values",
            s.code.len(),
            s.value_m.len()
        ));
    }
    Ok(s.code
        .iter()
        .zip(&s.value_m)
        .map(|(&code, &value_m)| Sample { code, value_m })
        .collect())
}

fn from_json<T: serde::de::DeserializeOwned>(text: &str, what: &str) -> Result<T, String> {
    serde_json::from_str(text).map_err(|e| format!("{what} {text:?}: {e}"))
}

fn plant_from_pb(p: &k::Plant) -> Result<PlantKeyframe, String> {
    let f = need(p.faults.as_ref(), "plant faults")?;
    let active = f
        .active
        .iter()
        .map(|a| {
            Ok(ActiveFault {
                fault: from_json(&a.fault_json, "an active fault")?,
                since_step: a.since_step,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    let history = f
        .history
        .iter()
        .map(|h| samples_from_pb(Some(h), "a delay ring"))
        .collect::<Result<Vec<_>, String>>()?;
    Ok(PlantKeyframe {
        step: p.step,
        x: p.x.clone(),
        speed_rad_per_s: need(p.speed_rad_per_s, "speed")?,
        angle_rad: need(p.angle_rad, "rotor angle")?,
        ramp: match &p.ramp {
            None => None,
            Some(r) => Some(SpeedRamp {
                target_rad_per_s: need(r.target_rad_per_s, "ramp target")?,
                accel_rad_per_s2: need(r.accel_rad_per_s2, "ramp acceleration")?,
            }),
        },
        amb_enabled: p.amb_enabled,
        unbalance: Unbalance {
            magnitude_kg_m: need(p.unbalance_kg_m, "unbalance")?,
            phase_rad: need(p.unbalance_phase_rad, "unbalance phase")?,
        },
        touchdown_contacts: p.touchdown_contacts,
        in_contact: p.in_contact,
        noise_rng: rng_from_pb(p.noise_rng.as_ref(), "sensor noise generator")?,
        faults: FaultsKeyframe {
            active,
            last_output: samples_from_pb(f.last_output.as_ref(), "last_output")?,
            stuck_at: samples_from_pb(f.stuck_at.as_ref(), "stuck_at")?,
            history,
            head: f.head,
            filled: f.filled,
            noise_rng: rng_from_pb(f.noise_rng.as_ref(), "fault noise generator")?,
            desired_current_a: f.desired_current_a.clone(),
        },
    })
}

fn link_from_pb(l: &k::LinkFaults) -> Result<LinkKeyframe, String> {
    let freeze = match k::Freeze::try_from(l.freeze) {
        Ok(k::Freeze::Off) => FreezeKeyframe::Off,
        Ok(k::Freeze::Armed) => FreezeKeyframe::Armed,
        Ok(k::Freeze::On) => {
            let m = need(l.frozen_frame.as_ref(), "frozen frame")?;
            let f = rotorhil_schema::frame_from_pb(m, l.frozen_sim_time_ns)
                .map_err(|e| format!("the frozen frame: {e}"))?;
            FreezeKeyframe::On {
                frame: FrameKeyframe::of(&f),
            }
        }
        Err(_) => return Err(format!("freeze state {}", l.freeze)),
    };
    let c = need(l.counters.as_ref(), "fault counters")?;
    Ok(LinkKeyframe {
        drop_frames: l.drop_frames,
        drop_commands: match &l.drop_commands {
            None => None,
            Some(d) => Some(CommandDropKeyframe {
                fraction: need(d.fraction, "command drop fraction")?,
                from_step: d.from_step,
                until_step: d.until_step,
            }),
        },
        duplicate_frames: l.duplicate_frames,
        extra_delay_steps: l.extra_delay_steps,
        freeze,
        rng: rng_from_pb(l.rng.as_ref(), "link fault generator")?,
        counters: FaultCounters {
            applied: c.applied,
            cleared: c.cleared,
            refused: c.refused,
            dropped_frames: c.dropped_frames,
            dropped_commands: c.dropped_commands,
            duplicated_frames: c.duplicated_frames,
            frozen_steps: c.frozen_steps,
        },
    })
}

fn sink_from_pb(s: &k::Sink) -> Result<SinkKeyframe, String> {
    let r = need(s.rejections.as_ref(), "rejection counters")?;
    let answers = s
        .answers
        .iter()
        .map(|a| {
            Ok(AnswerKeyframe {
                step: a.step,
                kind: match k::AnswerKind::try_from(a.kind) {
                    Ok(k::AnswerKind::AnswerInvalid) => AnswerKind::Invalid,
                    Ok(k::AnswerKind::AnswerValid) => AnswerKind::Valid,
                    Ok(k::AnswerKind::AnswerFrameDropped) => AnswerKind::FrameDropped,
                    Ok(k::AnswerKind::AnswerCommandDropped) => AnswerKind::CommandDropped,
                    Err(_) => return Err(format!("answer kind {}", a.kind)),
                },
                current_a: a.current_a.clone(),
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(SinkKeyframe {
        delay: s.delay,
        stride: s.stride,
        published: s.published,
        answers,
        last_good_a: s.last_good_a.clone(),
        last_good_step: s.last_good_step,
        rejections: Rejections {
            not_finite: r.not_finite,
            out_of_range: r.out_of_range,
            future_step: r.future_step,
            stale_step: r.stale_step,
            duplicate_step: r.duplicate_step,
        },
        late: s.late,
        missing_in_a_row: s.missing_in_a_row,
        safe_action_steps: s.safe_action_steps,
        accepted: s.accepted,
        newest_answered: s.newest_answered,
        applied: s.applied.as_ref().map(|a| AppliedKeyframe {
            at_step: a.at_step,
            answered_step: a.answered_step,
        }),
        link: link_from_pb(need(s.link.as_ref(), "link faults")?)?,
    })
}

fn pair(v: &[f64], what: &str) -> Result<[f64; 2], String> {
    v.try_into()
        .map_err(|_| format!("the controller's {what} has {} values, not 2", v.len()))
}

/// The keyframe of a message; an error names what is missing or does not fit.
pub(crate) fn keyframe_from_pb(m: &pb::Keyframe) -> Result<Keyframe, String> {
    let controller = match &m.controller {
        None => None,
        Some(c) => Some(
            c.axes
                .iter()
                .map(|a| {
                    Ok(AxisKeyframe {
                        lowpass: pair(&a.lowpass, "low-pass state")?,
                        rate: pair(&a.rate, "rate state")?,
                        notch: pair(&a.notch, "notch state")?,
                        integral: need(a.integral, "controller integral")?,
                        lowpass_prev: need(a.lowpass_prev, "controller lowpass_prev")?,
                        output_a: need(a.output_a, "controller output")?,
                        rejected: a.rejected,
                    })
                })
                .collect::<Result<Vec<_>, String>>()?,
        ),
    };
    Ok(Keyframe {
        version: m.version,
        step: m.step,
        plant: plant_from_pb(need(m.plant.as_ref(), "plant state")?)?,
        sink: sink_from_pb(need(m.sink.as_ref(), "command sink")?)?,
        injection: match &m.injection {
            None => None,
            Some(i) => Some(InjectionKeyframe {
                axis: i.axis,
                amplitude_a: need(i.amplitude_a, "injection amplitude")?,
                radians_per_step: need(i.radians_per_step, "injection phase step")?,
                start_step: i.start_step,
            }),
        },
        pending_clears: m
            .pending_clears
            .iter()
            .map(|c| {
                Ok(PendingClear {
                    step: c.step,
                    target: from_json(&c.target_json, "a pending clear's target")?,
                })
            })
            .collect::<Result<Vec<_>, String>>()?,
        last_command_a: m.last_command_a.clone(),
        last_injection: InjectedKeyframe {
            axis: m.last_injection_axis,
            current_a: need(m.last_injection_a, "last injection")?,
        },
        steps: m.steps,
        unlogged_events: m.unlogged_events,
        controller,
    })
}
