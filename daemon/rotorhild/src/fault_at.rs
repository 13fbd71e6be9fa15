//! `--fault-at TIME:KIND[:k=v,...]`: a fault at a simulated time, e.g.
//! `0.5s:sensor_dropout:channel=amb_x,duration_s=0.1` or `1.2:power_loss`. The keys are the
//! fault's own (read by `Fault::from_args`, the parser `rotorhil ctl fault` uses too) plus an
//! optional `duration_s`; the time is seconds or a duration with a unit (`500ms`).

use rotorhil_plant::fault::Fault;
use rotorhil_rt::lockstep::Event;
use rotorhil_rt::timeline::{TimedEvent, MAX_AT_S};

/// One `--fault-at` value: the event, and the text it came from (for a range error later).
#[derive(Debug, Clone, PartialEq)]
pub struct FaultAt {
    pub spec: String,
    pub event: TimedEvent,
}

/// clap's value parser: the message then names the flag and the value.
pub fn parse(spec: &str) -> Result<FaultAt, String> {
    let mut parts = spec.split(':');
    let (Some(time), Some(kind)) = (parts.next(), parts.next()) else {
        return Err(
            "expected TIME:KIND[:key=value,...], e.g. 0.5s:sensor_dropout:channel=amb_x,duration_s=0.1"
                .into(),
        );
    };
    let at_s = seconds(time)?;
    let mut args: Vec<&str> = parts
        .flat_map(|p| p.split(','))
        .filter(|a| !a.is_empty())
        .collect();
    let mut duration_s = None;
    if let Some(i) = args.iter().position(|a| a.starts_with("duration_s=")) {
        let text = &args.remove(i)["duration_s=".len()..];
        duration_s = Some(
            text.parse::<f64>()
                .ok()
                .filter(|d| d.is_finite() && *d > 0.0)
                .ok_or_else(|| {
                    format!("duration_s `{text}` is not a positive number of seconds")
                })?,
        );
    }
    let fault = Fault::from_args(kind, &args)?;
    Ok(FaultAt {
        spec: spec.to_owned(),
        event: TimedEvent {
            at_s,
            event: Event::Fault { fault, duration_s },
        },
    })
}

/// Seconds (`0.5`) or a duration with a unit (`0.5s`, `500ms`), 0 to [`MAX_AT_S`].
fn seconds(text: &str) -> Result<f64, String> {
    let s = match text.parse::<f64>() {
        Ok(v) => v,
        Err(_) => humantime::parse_duration(text)
            .map_err(|e| format!("time `{text}`: {e} (examples: 0.5, 0.5s, 500ms)"))?
            .as_secs_f64(),
    };
    if !(s.is_finite() && (0.0..=MAX_AT_S).contains(&s)) {
        return Err(format!("time `{text}`: expected 0 to {MAX_AT_S} s"));
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_plant::fault::ChannelName;

    #[test]
    fn the_documented_forms_parse() {
        let f = parse("0.5s:sensor_dropout:channel=amb_x,duration_s=0.1").expect("parses");
        assert_eq!(
            f.event,
            TimedEvent {
                at_s: 0.5,
                event: Event::Fault {
                    fault: Fault::SensorDropout {
                        channel: ChannelName::of("amb_x"),
                        reads: Default::default()
                    },
                    duration_s: Some(0.1)
                }
            }
        );
        let g = parse("500ms:sensor_dropout:channel=amb_x:duration_s=0.1").expect("colon too");
        assert_eq!(g.event, f.event);
        assert_eq!(parse("1.2:power_loss").expect("bare").event.at_s, 1.2);
    }

    #[test]
    fn bad_values_say_what_is_wrong() {
        for (spec, named) in [
            ("power_loss", "expected TIME:KIND"),
            ("x:power_loss", "time `x`"),
            ("-1:power_loss", "time `-1`"),
            ("1:warp", "warp"),
            // An unknown name is the rig's to refuse (run.rs, naming the flag); one no rig
            // could have is refused here.
            (
                "1:sensor_stuck:channel=amb_zzzzzzzzzzzzzzzzzzzzzzzz",
                "amb_zzz",
            ),
            ("1:power_loss:duration_s=-2", "duration_s `-2`"),
            ("1:sensor_offset:channel=amb_x,offset_m=NaN", "NaN"),
        ] {
            let e = parse(spec).expect_err(spec);
            assert!(e.contains(named), "{spec}: {e}");
        }
    }
}
