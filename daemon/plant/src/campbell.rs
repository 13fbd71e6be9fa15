//! Campbell diagram: whirl frequencies against speed, the 1× line, and the critical speeds
//! where forward or backward branches cross it.

use rayon::prelude::*;
use serde::Serialize;

use crate::lti::Lti;
use crate::modes::{modes_with_planar_threshold, ModesError, Whirl};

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

/// Computes the Campbell diagram of `lti` from 0 to `max_speed_rpm`.
///
/// At standstill no whirl direction exists; the first point is evaluated at a speed of
/// 1e-6 × the maximum so each mode is already split into its forward and backward branch.
pub fn campbell(lti: &Lti, options: &CampbellOptions) -> Result<Campbell, ModesError> {
    let points = options.points.max(2);
    let speeds: Vec<f64> = (0..points)
        .map(|k| options.max_speed_rpm * k as f64 / (points - 1) as f64)
        .collect();
    // Each speed is one independent eigen-analysis: spread over the cores, gathered in order,
    // so the diagram is the same bits on any number of threads.
    let per_speed: Vec<(Vec<f64>, Vec<f64>)> = (0..points)
        .into_par_iter()
        .map(|k| {
            let eval_rpm = if k == 0 {
                options.max_speed_rpm * 1e-6
            } else {
                speeds[k]
            };
            let ms = modes_with_planar_threshold(lti, eval_rpm * RAD_PER_S_PER_RPM, 0.0)?;
            let keep = |w: Whirl| {
                ms.iter()
                    .filter(move |m| {
                        m.whirl == w
                            && m.frequency_hz > 0.0
                            && m.frequency_hz <= options.max_frequency_hz
                            && m.damping_ratio.abs() <= options.max_damping_ratio
                    })
                    .map(|m| m.frequency_hz)
                    .collect::<Vec<f64>>()
            };
            Ok((keep(Whirl::Forward), keep(Whirl::Backward)))
        })
        .collect::<Result<_, ModesError>>()?;
    let mut forward: Vec<Vec<f64>> = Vec::new();
    let mut backward: Vec<Vec<f64>> = Vec::new();
    for (k, (f, b)) in per_speed.into_iter().enumerate() {
        push_branches(&mut forward, f, k);
        push_branches(&mut backward, b, k);
    }
    for branches in [&mut forward, &mut backward] {
        for b in branches.iter_mut() {
            b.resize(points, f64::NAN);
        }
    }
    let mut critical = Vec::new();
    for (whirl, branches) in [(Whirl::Forward, &forward), (Whirl::Backward, &backward)] {
        for (branch, f) in branches.iter().enumerate() {
            critical.extend(
                crossings(&speeds, f)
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
    Ok(Campbell {
        speeds_rpm: speeds,
        forward_hz: forward,
        backward_hz: backward,
        critical_speeds: critical,
    })
}

/// Appends this speed's sorted frequencies to the branches, opening new ones (NaN-padded).
fn push_branches(branches: &mut Vec<Vec<f64>>, mut freqs: Vec<f64>, k: usize) {
    freqs.sort_by(f64::total_cmp);
    for (i, f) in freqs.into_iter().enumerate() {
        if i == branches.len() {
            branches.push(vec![f64::NAN; k]);
        }
        let b = &mut branches[i];
        b.resize(k, f64::NAN);
        b.push(f);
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
