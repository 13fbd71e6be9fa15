//! The rotor angle, integrated exactly from the speed, and the disk unbalance force it drives.
//!
//! Speed changes are linear ramps within a step, so the angle over a step is
//! `θ += Ω T + ½ α T²` exactly; it is kept in `[0, 2π)` so its resolution never degrades over a
//! long run. Everything here is plain arithmetic on `f64`: the same inputs give the same bits.

use std::f64::consts::TAU;

/// The rotor's angle and speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorAngle {
    /// Angle in `[0, 2π)` (rad).
    pub angle_rad: f64,
    /// Spin speed (rad/s).
    pub speed_rad_per_s: f64,
}

impl RotorAngle {
    /// At angle 0 spinning at `speed_rad_per_s`.
    pub fn new(speed_rad_per_s: f64) -> Self {
        RotorAngle {
            angle_rad: 0.0,
            speed_rad_per_s,
        }
    }

    /// Advances one step of `step_s` with constant angular acceleration `accel_rad_per_s2`.
    pub fn advance(&mut self, step_s: f64, accel_rad_per_s2: f64) {
        let d = self.speed_rad_per_s * step_s + 0.5 * accel_rad_per_s2 * step_s * step_s;
        self.angle_rad = (self.angle_rad + d).rem_euclid(TAU);
        self.speed_rad_per_s += accel_rad_per_s2 * step_s;
    }
}

/// A mass unbalance: `m e` (kg·m) at a phase (rad) relative to the rotor's angle zero.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Unbalance {
    pub magnitude_kg_m: f64,
    pub phase_rad: f64,
}

impl Unbalance {
    /// The force (N, x and y) the unbalance exerts on the shaft at this angle, speed and
    /// acceleration: `m e (Ω² r̂ + α t̂)`, with `r̂ = (cos φ, sin φ)`, `t̂ = (−sin φ, cos φ)` and
    /// `φ` the unbalance's angle. x and y are 90° apart, as in the thesis's Simulink model.
    pub fn force_n(&self, rotor: &RotorAngle, accel_rad_per_s2: f64) -> (f64, f64) {
        let phi = rotor.angle_rad + self.phase_rad;
        let (s, c) = phi.sin_cos();
        let w2 = rotor.speed_rad_per_s * rotor.speed_rad_per_s;
        let me = self.magnitude_kg_m;
        (
            me * (w2 * c - accel_rad_per_s2 * s),
            me * (w2 * s + accel_rad_per_s2 * c),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_speed_angle_is_speed_times_time_modulo_a_turn() {
        let mut r = RotorAngle::new(2000.0 * TAU / 60.0);
        let dt = 50e-6;
        for _ in 0..20_000 {
            r.advance(dt, 0.0);
        }
        let expected = (r.speed_rad_per_s * 20_000.0 * dt).rem_euclid(TAU);
        assert!(
            (r.angle_rad - expected).abs() < 1e-9,
            "{} vs {expected}",
            r.angle_rad
        );
    }

    #[test]
    fn ramp_integrates_speed_exactly() {
        // From rest at α: θ = ½ α t², Ω = α t.
        let mut r = RotorAngle::new(0.0);
        let (alpha, dt, n) = (100.0, 1e-4, 1000);
        for _ in 0..n {
            r.advance(dt, alpha);
        }
        let t = dt * n as f64;
        assert!((r.speed_rad_per_s - alpha * t).abs() < 1e-9);
        assert!((r.angle_rad - (0.5 * alpha * t * t).rem_euclid(TAU)).abs() < 1e-9);
    }

    #[test]
    fn unbalance_force_is_centrifugal() {
        let u = Unbalance {
            magnitude_kg_m: 2.3e-5,
            phase_rad: 0.0,
        };
        let r = RotorAngle {
            angle_rad: 0.0,
            speed_rad_per_s: 200.0,
        };
        let (fx, fy) = u.force_n(&r, 0.0);
        assert!((fx - 2.3e-5 * 4.0e4).abs() < 1e-12 && fy.abs() < 1e-15);
    }
}
