//! Forces at any station of the rotor, as velocity kicks: `Δq̇ = M⁻¹ Tᵀ J` for an impulse `J`
//! (N·s) at a station, with `T` the station's translation row. The step model has held-force
//! inputs only at the disk, the AMB and the touchdown bearing; kicks reach every station
//! without a Γ column per station.
//!
//! - An impulse ([`crate::fault::Fault::ForceImpulse`]) is one kick: exact for an ideal
//!   (infinitely short) blow.
//! - A held force `F` ([`crate::fault::Fault::ForceStep`]) is the trapezoidal rule over each
//!   step: `F·T/2` at the step it starts, `F·T` at every step boundary while it lasts, and
//!   `F·T/2` when it is cleared. Against a truly held force this errs by `O((ωT)²)` relative for
//!   a mode of angular frequency `ω` (the kicks excite the same mean force, with a ripple that
//!   vanishes at low frequency): about 0.01 % at the first modes (≈ 30 Hz, T = 50 µs), a few %
//!   at the reduced model's highest modes (1500 Hz), which a static or low-frequency response
//!   barely contains.
//!
//! Stations: the FE model has a point per station (station `s` is point `s − 1`). The
//! three-mass model has three points (left, middle, right mass); a station acts on the mass
//! nearest to it along the shaft, the masses sitting at the bushing, the disk and the AMB force
//! stations (so station 14 acts on the middle mass, station 28 on the right one).

use nalgebra::{DMatrix, DVector};

use crate::mechanical::{Location, MechanicalModel};
use crate::rig::Rig;

/// The kick vectors `M⁻¹ Tᵀ` of every station and both axes (m × stations each).
#[derive(Debug, Clone, PartialEq)]
pub struct StationKicks {
    x: DMatrix<f64>,
    y: DMatrix<f64>,
    /// Generalised coordinates `m`: velocities are states `m..2m`.
    dofs: usize,
}

impl StationKicks {
    /// Precomputes the kicks; `m_inv` is the inverse mass matrix of `mech`.
    pub fn new(rig: &Rig, mech: &MechanicalModel, m_inv: &DMatrix<f64>) -> Self {
        let stations = rig.rotor.stations.len();
        let m = mech.dof_count();
        let p = mech.points.len();
        let point_of_station: Vec<usize> = if p == stations {
            (0..stations).collect()
        } else {
            nearest_mass(rig, mech)
        };
        let mut x = DMatrix::zeros(m, stations);
        let mut y = DMatrix::zeros(m, stations);
        for (s, &pt) in point_of_station.iter().enumerate() {
            let tx = mech.translation.row(pt).transpose();
            let ty = mech.translation.row(p + pt).transpose();
            x.set_column(s, &(m_inv * tx));
            y.set_column(s, &(m_inv * ty));
        }
        StationKicks { x, y, dofs: m }
    }

    /// Adds the impulse `(jx, jy)` (N·s) at 1-based `station` to the velocities of the linear
    /// state `state` (`[q, q̇, …]`). A station outside the rotor does nothing (the fault's
    /// validation refuses it before it gets here). No allocation.
    pub fn kick(&self, state: &mut DVector<f64>, station: usize, jx: f64, jy: f64) {
        if station == 0 || station > self.x.ncols() {
            return;
        }
        let s = station - 1;
        let mut v = state.rows_mut(self.dofs, self.dofs);
        v.axpy(jx, &self.x.column(s), 1.0);
        v.axpy(jy, &self.y.column(s), 1.0);
    }
}

/// For a model with fewer points than stations (the three-mass model): each station's nearest
/// point along the shaft, the points sitting at the bushing, disk and AMB-force stations.
pub(crate) fn nearest_mass(rig: &Rig, mech: &MechanicalModel) -> Vec<usize> {
    let st = &rig.rotor.stations;
    let mut z = Vec::with_capacity(st.len());
    let mut acc = 0.0;
    for s in st {
        z.push(acc);
        acc += s.element_length_m;
    }
    let anchors: Vec<(usize, f64)> = crate::mechanical::location_stations(&rig.spec)
        .into_iter()
        .filter(|(l, _)| {
            matches!(
                l,
                Location::Bushing | Location::Unbalance | Location::AmbForce
            )
        })
        .filter_map(|(loc, station)| {
            let pt = mech.point_of(loc).ok()?;
            Some((pt, z.get(station.wrapping_sub(1)).copied()?))
        })
        .collect();
    z.iter()
        .map(|&zs| {
            anchors
                .iter()
                .min_by(|a, b| (a.1 - zs).abs().total_cmp(&(b.1 - zs).abs()))
                .map_or(0, |a| a.0)
        })
        .collect()
}
