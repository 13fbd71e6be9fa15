//! Campbell diagram: whirl frequencies against speed, the 1× line, and the critical speeds
//! where forward or backward branches cross it, with the damping ratio of every branch point.
//!
//! [`campbell_of`] takes the modes at a speed from a function, so it serves any loop: the
//! continuous model ([`campbell`], whose matrix is affine in the speed) and the discrete loop
//! (`Φ = e^{AT}`, which is not).

use rayon::prelude::*;
use serde::Serialize;

use crate::lti::Lti;
use nalgebra::Complex;

use crate::modes::{modes_kept, Mode, ModesError, Whirl};

/// Revolutions per minute to rad/s.
pub const RAD_PER_S_PER_RPM: f64 = std::f64::consts::TAU / 60.0;

/// A Campbell diagram. Branch `k` of a direction is its `k`-th lowest whirl frequency at each
/// speed (NaN where that speed has fewer such modes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Campbell {
    pub speeds_rpm: Vec<f64>,
    pub forward_hz: Vec<Vec<f64>>,
    pub backward_hz: Vec<Vec<f64>>,
    pub critical_speeds: Vec<CriticalSpeed>,
}

/// A crossing of a whirl branch with the 1× (synchronous) line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CriticalSpeed {
    pub whirl: Whirl,
    /// Branch number, 0 = the lowest of its direction.
    pub branch: usize,
    pub speed_rpm: f64,
    pub frequency_hz: f64,
}

/// Options of [`campbell`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampbellOptions {
    pub max_speed_rpm: f64,
    pub points: usize,
    /// Modes above this frequency are left out (controller filter poles, truncated modes).
    pub max_frequency_hz: f64,
    /// Modes with `|ζ|` above this are left out (overdamped local modes, filter poles, and the
    /// divergent root of the AMB's negative stiffness, which turns complex at speed).
    pub max_damping_ratio: f64,
}

impl CampbellOptions {
    /// Whether a root `λ` is drawn: a positive frequency up to `max_frequency_hz` and `|ζ|` up
    /// to `max_damping_ratio`, computed as [`Mode`] computes them (so filtering the roots
    /// first keeps exactly the modes the diagram keeps).
    pub fn keeps_root(&self, lambda: Complex<f64>) -> bool {
        let frequency_hz = lambda.im.abs() / std::f64::consts::TAU;
        let magnitude = lambda.norm();
        let damping_ratio = if magnitude > 0.0 {
            -lambda.re / magnitude
        } else {
            0.0
        };
        self.keeps(frequency_hz, damping_ratio)
    }

    /// Whether a mode of this frequency and damping ratio is drawn.
    fn keeps(&self, frequency_hz: f64, damping_ratio: f64) -> bool {
        frequency_hz > 0.0
            && frequency_hz <= self.max_frequency_hz
            && damping_ratio.abs() <= self.max_damping_ratio
    }
}

/// A Campbell diagram and the damping ratio of each branch point: `forward_damping_ratio[b][i]`
/// belongs to `forward_hz[b][i]` (NaN, `null` in JSON, where that is NaN).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DampedCampbell {
    #[serde(flatten)]
    pub diagram: Campbell,
    pub forward_damping_ratio: Vec<Vec<f64>>,
    pub backward_damping_ratio: Vec<Vec<f64>>,
}

/// Computes the Campbell diagram of `lti` from 0 to `max_speed_rpm`.
pub fn campbell(lti: &Lti, options: &CampbellOptions) -> Result<Campbell, ModesError> {
    campbell_of(options, |w| {
        modes_kept(lti, w, 0.0, |lambda| options.keeps_root(lambda))
    })
    .map(|d| d.diagram)
}

/// The diagram from 0 to `options.max_speed_rpm`, `modes_at(speed_rad_per_s)` giving the
/// modes at one speed (classified with a planar threshold of 0, as `campbell` does). At
/// standstill it is evaluated at 1e-6 × the maximum speed so each mode has its direction.
///
/// Each speed is one independent eigen-analysis: the speeds are spread over the cores and
/// gathered in order, so the diagram is the same bits on any number of threads.
pub fn campbell_of<E: Send>(
    options: &CampbellOptions,
    modes_at: impl Fn(f64) -> Result<Vec<Mode>, E> + Sync,
) -> Result<DampedCampbell, E> {
    let points = options.points.max(2);
    let speeds: Vec<f64> = (0..points)
        .map(|k| options.max_speed_rpm * k as f64 / (points - 1) as f64)
        .collect();
    // Per speed, the kept (frequency, damping ratio) pairs of each direction.
    let per_speed: Vec<(Points, Points)> = (0..points)
        .into_par_iter()
        .map(|k| {
            let eval_rpm = if k == 0 {
                options.max_speed_rpm * 1e-6
            } else {
                speeds[k]
            };
            let ms = modes_at(eval_rpm * RAD_PER_S_PER_RPM)?;
            let keep = |w: Whirl| {
                ms.iter()
                    .filter(|m| m.whirl == w && options.keeps(m.frequency_hz, m.damping_ratio))
                    .map(|m| (m.frequency_hz, m.damping_ratio))
                    .collect::<Vec<_>>()
            };
            Ok((keep(Whirl::Forward), keep(Whirl::Backward)))
        })
        .collect::<Result<_, E>>()?;
    let mut forward: Branches = Vec::new();
    let mut backward: Branches = Vec::new();
    for (k, (f, b)) in per_speed.into_iter().enumerate() {
        push_branches(&mut forward, f, k);
        push_branches(&mut backward, b, k);
    }
    for branches in [&mut forward, &mut backward] {
        for b in branches.iter_mut() {
            b.resize(points, (f64::NAN, f64::NAN));
        }
    }
    let mut critical = Vec::new();
    for (whirl, branches) in [(Whirl::Forward, &forward), (Whirl::Backward, &backward)] {
        for (branch, b) in branches.iter().enumerate() {
            let f: Vec<f64> = b.iter().map(|p| p.0).collect();
            critical.extend(
                crossings(&speeds, &f)
                    .into_iter()
                    .map(|(speed_rpm, frequency_hz)| CriticalSpeed {
                        whirl,
                        branch,
                        speed_rpm,
                        frequency_hz,
                    }),
            );
        }
    }
    critical.sort_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm));
    let split = |branches: &Branches, part: fn(&(f64, f64)) -> f64| -> Vec<Vec<f64>> {
        branches
            .iter()
            .map(|b| b.iter().map(part).collect())
            .collect()
    };
    Ok(DampedCampbell {
        diagram: Campbell {
            speeds_rpm: speeds,
            forward_hz: split(&forward, |p| p.0),
            backward_hz: split(&backward, |p| p.0),
            critical_speeds: critical,
        },
        forward_damping_ratio: split(&forward, |p| p.1),
        backward_damping_ratio: split(&backward, |p| p.1),
    })
}

/// `(frequency_hz, damping_ratio)` of the modes of one direction at one speed.
type Points = Vec<(f64, f64)>;

/// Per branch, `(frequency_hz, damping_ratio)` at each speed.
type Branches = Vec<Vec<(f64, f64)>>;

/// Appends this speed's modes, sorted by frequency, to the branches, opening new ones
/// (NaN-padded).
fn push_branches(branches: &mut Branches, mut modes: Vec<(f64, f64)>, k: usize) {
    modes.sort_by(|p, q| p.0.total_cmp(&q.0));
    let nan = (f64::NAN, f64::NAN);
    for (i, m) in modes.into_iter().enumerate() {
        if i == branches.len() {
            branches.push(vec![nan; k]);
        }
        let b = &mut branches[i];
        b.resize(k, nan);
        b.push(m);
    }
}

/// Where `f(speed)` crosses the 1× line `speed/60`, by linear interpolation.
fn crossings(speeds_rpm: &[f64], f_hz: &[f64]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for k in 1..speeds_rpm.len() {
        let (s0, s1) = (speeds_rpm[k - 1], speeds_rpm[k]);
        let (g0, g1) = (f_hz[k - 1] - s0 / 60.0, f_hz[k] - s1 / 60.0);
        if g0.is_finite() && g1.is_finite() && g0 > 0.0 && g1 <= 0.0 {
            let t = g0 / (g0 - g1);
            let s = s0 + t * (s1 - s0);
            out.push((s, s / 60.0));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller_spec::ControllerSpec;
    use crate::mechanical::{MechanicalModel, Supports};
    use crate::modes::modes_with_planar_threshold;
    use crate::rig::Rig;

    #[test]
    fn the_damping_ratio_of_each_branch_point_is_that_of_its_mode() {
        let rig = Rig::builtin().expect("rig");
        let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
        let spec = ControllerSpec::resolve("B").expect("B");
        let lti = Lti::closed_loop(&mech, &rig, &spec).expect("closed loop");
        let options = CampbellOptions {
            max_speed_rpm: 15_000.0,
            points: 12,
            max_frequency_hz: 1000.0,
            max_damping_ratio: 0.5,
        };
        let damped = campbell_of(&options, |w| modes_with_planar_threshold(&lti, w, 0.0))
            .expect("campbell_of");
        // `campbell` is the same diagram without the damping.
        assert_eq!(
            serde_json::to_string(&damped.diagram).expect("json"),
            serde_json::to_string(&campbell(&lti, &options).expect("campbell")).expect("json")
        );
        assert!(!damped.diagram.critical_speeds.is_empty());
        // Each damping ratio is the one of the mode at that frequency.
        let rpm = damped.diagram.speeds_rpm[5];
        let ms = modes_with_planar_threshold(&lti, rpm * RAD_PER_S_PER_RPM, 0.0).expect("modes");
        for (b, f) in damped.diagram.forward_hz.iter().enumerate() {
            if f[5].is_nan() {
                continue;
            }
            let m = ms
                .iter()
                .find(|m| m.whirl == Whirl::Forward && m.frequency_hz == f[5])
                .expect("the branch's mode");
            assert_eq!(damped.forward_damping_ratio[b][5], m.damping_ratio);
            assert!(m.damping_ratio > 0.0 && m.damping_ratio <= 0.5);
        }
    }
}
