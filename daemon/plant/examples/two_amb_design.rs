//! Exploration for the two-AMB rig's controller: closed-loop roots with B per axis and variants.
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::modes::modes;
use rotorhil_plant::rig::Rig;

fn main() {
    let rig = match std::env::var("RIG") {
        Ok(p) => Rig::load(std::path::Path::new(&p)).expect("rig"),
        Err(_) => Rig::builtin_two_amb().expect("rig"),
    };
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
    let b = ControllerSpec::resolve(&std::env::var("CTRL").unwrap_or("B".into())).expect("B");
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("num"))
        .collect();
    let mut c = b.clone();
    let which: Vec<&str> = match std::env::var("AXES").as_deref() {
        Ok("all") => vec!["amb1_x", "amb1_y", "amb2_x", "amb2_y"],
        Ok("amb2") => vec!["amb2_x", "amb2_y"],
        _ => vec!["amb1_x", "amb1_y"],
    };
    if args.len() >= 2 {
        for name in which {
            let mut s = b.axis.get(name).cloned().unwrap_or(if name.ends_with('x') {
                b.x.clone()
            } else {
                b.y.clone()
            });
            s.kp_a_per_um = args[0];
            s.kd_a_s_per_um = args[1];
            if args.len() >= 3 {
                s.notch_hz = args[2];
            }
            if args.len() >= 4 {
                s.notch_damping_ratio = args[3];
            }
            if args.len() >= 5 {
                s.lowpass_hz = args[4];
            }
            c.axis.insert(name.into(), s);
        }
    }
    let lti = Lti::closed_loop(&mech, &rig, &c).expect("cl");
    for rpm in [0.0, 15000.0] {
        let ms = modes(&lti, rpm * std::f64::consts::TAU / 60.0).expect("modes");
        let worst = ms
            .iter()
            .map(|m| m.growth_rate_per_s)
            .fold(f64::NEG_INFINITY, f64::max);
        println!("{rpm} rpm worst {worst:.2}");
        for m in ms.iter().filter(|m| m.growth_rate_per_s > -5.0) {
            println!(
                "  {:.1} Hz zeta {:.4} growth {:.2} {:?}",
                m.frequency_hz, m.damping_ratio, m.growth_rate_per_s, m.whirl
            );
        }
        let osc: Vec<String> = ms
            .iter()
            .filter(|m| m.frequency_hz > 1.0 && m.damping_ratio.abs() <= 0.5)
            .take(4)
            .map(|m| format!("{:.1}/{:.3}", m.frequency_hz, m.damping_ratio))
            .collect();
        println!("  first: {}", osc.join(" "));
    }
}
