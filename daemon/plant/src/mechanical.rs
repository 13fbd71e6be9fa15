//! A linear mechanical model in generalised coordinates, common to the FE rotor (full-order or
//! modally reduced) and the three-mass model:
//!
//! `M q̈ + (C + Ω G) q̇ + K q = Bᵀ f`, with physical translations `u = T q` at named points.
//!
//! Speed enters only through `Ω G`. Everything the state-space assembly, the eigen-analysis and
//! the plant step need is here: the matrices, the rows of `T` for the signals, the rigid-body
//! subspace for classifying modes, and the point pairs for classifying whirl.

use nalgebra::{DMatrix, DVector, RowDVector};

use crate::modal::{ModalError, PlaneModes};
use crate::residual::reduced_basis;
use crate::rig::Rig;
use crate::rotor::{block_diagonal, Dof, FreeFreeRotor};

/// A lateral direction. `y` is vertical (gravity acts along −y), `x` horizontal. On the
/// thesis layout, `X as u8` / `Y as u8` are also the AMB axis and sensor numbers of the AMB's
/// own channels (axes 0 and 1, sensors 0 and 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Axis {
    X = 0,
    Y = 1,
}

/// A point of the rig that a signal or force refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Location {
    /// Where the bushing acts (station 2 / the left mass).
    Bushing,
    /// Where the unbalance acts (the disk, station 14 / the middle mass).
    Unbalance,
    /// The disk probes (station 14 / the middle mass).
    DiskProbe,
    /// The AMB sensor (station 26 / the right mass: collocated in the three-mass model).
    AmbSensor,
    /// The AMB force centre (station 28 / the right mass).
    AmbForce,
    /// The touchdown bearing (station 28 / the right mass).
    Touchdown,
}

/// Which supports act on the rotor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Supports {
    /// No supports at all.
    FreeFree,
    /// The linear bearings and every AMB's negative position stiffness `K_x` along each of its
    /// axes (open loop).
    Supported,
    /// The linear bearings only (the RK-4 bushing): the AMB force comes from the force law,
    /// outside the linear model.
    BushingOnly,
}

/// A channel of the rig on the model: a sensor (what it reads) or an AMB axis (where and
/// along which direction its force acts), in rig order.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// The rig's name (a sensor's name; an AMB axis is named after its position sensor).
    pub name: String,
    /// Point index (see [`MechanicalModel::points`]).
    pub point: usize,
    /// `(cos, sin)` of its direction from x toward y, exact at multiples of 90°
    /// ([`crate::rig_layout::direction`]).
    pub direction: (f64, f64),
}

/// One point where translations are known, by index into the translation rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub name: String,
    /// 1-based station of the rotor file, or the mass number (1 left, 2 middle, 3 right).
    pub station: usize,
}

/// A linear mechanical model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MechanicalModel {
    pub mass: DMatrix<f64>,
    pub damping: DMatrix<f64>,
    pub stiffness: DMatrix<f64>,
    pub gyroscopic: DMatrix<f64>,
    /// `2p × m`: rows `0..p` are the x translations of the points, rows `p..2p` the y ones.
    pub translation: DMatrix<f64>,
    pub points: Vec<Point>,
    /// Point index of each [`Location`].
    location_points: Vec<(Location, usize)>,
    /// The rig's sensors, in rig order: output `Sensor(k)` of the state-space models.
    pub sensors: Vec<Channel>,
    /// The rig's AMB current axes, in rig order: input `Current(k)` / `AxisForce(k)`.
    pub axes: Vec<Channel>,
    /// Point index of each touchdown bearing, in rig order (`TouchdownForce(t, _)` …).
    pub touchdowns: Vec<usize>,
    /// M-orthonormal basis of the free-free rigid-body motions, in generalised coordinates
    /// (`m × r`, possibly `r = 0`).
    pub rigid_modes: DMatrix<f64>,
    /// Generalised force of a unit gravity (1 m/s²) acting along −y on every mass of the
    /// rotor: `−Tᵀ`-weighted consistent masses, so the FE shaft's own weight is distributed
    /// exactly as its mass is.
    pub gravity_load_per_m_per_s2: DVector<f64>,
    /// A short description for reports ("FE, 14 modes below 1500 Hz", …).
    pub description: String,
}

/// Why a model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Modal(#[from] ModalError),
    #[error("the model has no point for {0:?}")]
    NoSuchLocation(Location),
    #[error("the rig has no [three_mass] table (Table III's approximation exists for the thesis rig only)")]
    NoThreeMass,
}

impl MechanicalModel {
    /// Number of generalised coordinates.
    pub fn dof_count(&self) -> usize {
        self.mass.nrows()
    }

    /// Point index of a location.
    pub fn point_of(&self, location: Location) -> Result<usize, ModelError> {
        self.location_points
            .iter()
            .find(|(l, _)| *l == location)
            .map(|&(_, p)| p)
            .ok_or(ModelError::NoSuchLocation(location))
    }

    /// The row of `T` giving the translation at `location` along `axis`.
    pub fn translation_row(
        &self,
        location: Location,
        axis: Axis,
    ) -> Result<RowDVector<f64>, ModelError> {
        let p = self.point_of(location)?;
        let row = match axis {
            Axis::X => p,
            Axis::Y => self.points.len() + p,
        };
        Ok(self.translation.row(row).into_owned())
    }

    /// The row of `T` giving the translation of a channel's point along its direction:
    /// exactly the x or y row for a 0° or 90° channel.
    pub fn channel_row(&self, channel: &Channel) -> RowDVector<f64> {
        let p = self.points.len();
        let x = self.translation.row(channel.point);
        let y = self.translation.row(p + channel.point);
        match channel.direction {
            (c, 0.0) => x * c,
            (0.0, s) => y * s,
            (c, s) => x * c + y * s,
        }
    }

    /// Adds `f = −k (d_a·u) d_b − c (d_a·u̇) d_b` at a point, `d_a`, `d_b` unit directions: one
    /// term of a bearing's stiffness and damping matrices.
    fn add_coupling(
        &mut self,
        point: usize,
        from: (f64, f64),
        to: (f64, f64),
        stiffness_n_per_m: f64,
        damping_n_s_per_m: f64,
    ) {
        let ch = |direction| Channel {
            name: String::new(),
            point,
            direction,
        };
        let ta = self.channel_row(&ch(from));
        let tb = self.channel_row(&ch(to));
        let tt = tb.transpose() * &ta;
        self.stiffness += &tt * stiffness_n_per_m;
        self.damping += &tt * damping_n_s_per_m;
    }

    /// The linear bearings' `K` and `C` (cross terms only when nonzero), then, with
    /// `Supported`, every AMB axis's `K_x` along its direction: in rig order, x before y.
    fn add_supports(
        &mut self,
        rig: &Rig,
        supports: Supports,
        point_of_station: impl Fn(usize) -> usize,
    ) {
        if supports == Supports::FreeFree {
            return;
        }
        let (x, y) = ((1.0, 0.0), (0.0, 1.0));
        for b in rig.spec.linear_bearings() {
            let p = point_of_station(b.station);
            self.add_coupling(p, x, x, b.kxx_n_per_m, b.cxx_n_s_per_m);
            if b.kxy_n_per_m != 0.0 || b.cxy_n_s_per_m != 0.0 {
                self.add_coupling(p, y, x, b.kxy_n_per_m, b.cxy_n_s_per_m);
            }
            if b.kyx_n_per_m != 0.0 || b.cyx_n_s_per_m != 0.0 {
                self.add_coupling(p, x, y, b.kyx_n_per_m, b.cyx_n_s_per_m);
            }
            self.add_coupling(p, y, y, b.kyy_n_per_m, b.cyy_n_s_per_m);
        }
        if supports == Supports::Supported {
            for a in rig.spec.ambs() {
                let p = point_of_station(a.force_station);
                for &deg in &a.axis_angles_deg {
                    let d = crate::rig_layout::direction(deg);
                    self.add_coupling(p, d, d, a.position_stiffness_n_per_m, 0.0);
                }
            }
        }
    }

    /// The rig's sensor and AMB-axis channels on this model's points.
    fn set_channels(&mut self, rig: &Rig, point_of_station: impl Fn(usize) -> usize) {
        let spec = &rig.spec;
        self.sensors = spec
            .sensor
            .iter()
            .map(|s| Channel {
                name: s.name.clone(),
                point: point_of_station(s.station),
                direction: crate::rig_layout::direction(s.angle_deg),
            })
            .collect();
        self.axes = spec
            .ambs()
            .flat_map(|a| {
                let p = point_of_station(a.force_station);
                a.axis_angles_deg
                    .iter()
                    .zip(&a.sensors)
                    .map(move |(&deg, name)| Channel {
                        name: name.clone(),
                        point: p,
                        direction: crate::rig_layout::direction(deg),
                    })
            })
            .collect();
        self.touchdowns = spec
            .touchdown
            .iter()
            .map(|t| point_of_station(t.station))
            .collect();
    }

    /// The row of `T` giving the translation at point `point` along `axis`.
    pub fn point_row(&self, point: usize, axis: Axis) -> RowDVector<f64> {
        let row = match axis {
            Axis::X => point,
            Axis::Y => self.points.len() + point,
        };
        self.translation.row(row).into_owned()
    }

    /// Adds a spring and damper to ground at `location` along `axis`.
    pub fn add_spring(
        &mut self,
        location: Location,
        axis: Axis,
        stiffness_n_per_m: f64,
        damping_n_s_per_m: f64,
    ) -> Result<(), ModelError> {
        let t = self.translation_row(location, axis)?;
        let tt = t.transpose() * &t;
        self.stiffness += &tt * stiffness_n_per_m;
        self.damping += &tt * damping_n_s_per_m;
        Ok(())
    }

    /// The finite-element rotor of a rig, full-order or reduced to the free-free modes below
    /// the rig's cutoff, with the chosen supports.
    pub fn finite_element(
        rig: &Rig,
        supports: Supports,
        full_order: bool,
    ) -> Result<Self, ModelError> {
        let spec = &rig.spec;
        let rotor = FreeFreeRotor::assemble(&rig.rotor, spec.rig.poisson_ratio);
        let modes = PlaneModes::solve(&rotor.plane_mass, &rotor.plane_stiffness)?;
        let n = rotor.station_count();
        let zeta = spec.shaft_damping.modal_damping_ratio;
        let plane_dofs = 2 * n;

        // x translations of every station in one plane's coordinates.
        let mut select = DMatrix::zeros(n, plane_dofs);
        for i in 0..n {
            select[(i, 2 * i)] = 1.0;
        }
        // −M w, w = unit translation of one plane: the weight of one unit of gravity.
        let mut unit_translation = DVector::zeros(plane_dofs);
        for i in 0..n {
            unit_translation[2 * i] = 1.0;
        }
        let plane_gravity = -(&rotor.plane_mass * &unit_translation);
        let mut model = if full_order {
            let phi = &modes.shapes;
            let m = &rotor.plane_mass;
            let modal_c =
                DMatrix::from_diagonal(&modes.frequencies_rad_per_s.map(|w| 2.0 * zeta * w));
            let plane_c = m * phi * modal_c * phi.transpose() * m;
            let rigid_plane = phi.columns(0, modes.rigid_count).into_owned();
            MechanicalModel {
                mass: rotor.mass(),
                damping: block_diagonal(&plane_c),
                stiffness: rotor.stiffness(),
                gyroscopic: rotor.gyroscopic(),
                translation: block_diagonal_rect(&select),
                points: Vec::new(),
                location_points: Vec::new(),
                sensors: Vec::new(),
                axes: Vec::new(),
                touchdowns: Vec::new(),
                rigid_modes: block_diagonal_rect(&rigid_plane),
                gravity_load_per_m_per_s2: {
                    let mut g = DVector::zeros(2 * plane_dofs);
                    g.rows_mut(plane_dofs, plane_dofs).copy_from(&plane_gravity);
                    g
                },
                description: format!("FE full order, {} DOF", rotor.dof_count()),
            }
        } else {
            let kept = modes.count_below(spec.reduction.mode_cutoff_hz);
            let correction = spec.reduction.static_correction;
            let basis = reduced_basis(&modes, kept, &attachment_dofs(spec), zeta, correction);
            let k = kept + basis.residual_count;
            let phi = basis.shapes;
            let w = basis.frequencies_rad_per_s;
            let plane_polar = phi.transpose() * &rotor.plane_polar * &phi;
            let h = k;
            let mut g = DMatrix::zeros(2 * h, 2 * h);
            g.view_mut((0, h), (h, h)).copy_from(&plane_polar);
            g.view_mut((h, 0), (h, h)).copy_from(&(-&plane_polar));
            let mut rigid = DMatrix::zeros(2 * h, 2 * modes.rigid_count);
            for r in 0..modes.rigid_count {
                rigid[(r, r)] = 1.0;
                rigid[(h + r, modes.rigid_count + r)] = 1.0;
            }
            let mut gravity = DVector::zeros(2 * h);
            gravity
                .rows_mut(h, h)
                .copy_from(&(phi.transpose() * &plane_gravity));
            MechanicalModel {
                gravity_load_per_m_per_s2: gravity,
                mass: DMatrix::identity(2 * h, 2 * h),
                damping: block_diagonal(&basis.damping),
                stiffness: block_diagonal(&DMatrix::from_diagonal(&w.map(|w| w * w))),
                gyroscopic: g,
                translation: block_diagonal_rect(&(&select * &phi)),
                points: Vec::new(),
                location_points: Vec::new(),
                sensors: Vec::new(),
                axes: Vec::new(),
                touchdowns: Vec::new(),
                rigid_modes: rigid,
                description: if correction {
                    format!(
                        "FE reduced: {} free-free modes per plane below {} Hz ({} rigid) and {} \
                         residual-flexibility modes, {} DOF",
                        kept,
                        spec.reduction.mode_cutoff_hz,
                        modes.rigid_count,
                        basis.residual_count,
                        2 * k
                    )
                } else {
                    format!(
                        "FE reduced: {} free-free modes per plane below {} Hz ({} rigid), {} DOF",
                        k,
                        spec.reduction.mode_cutoff_hz,
                        modes.rigid_count,
                        2 * k
                    )
                },
            }
        };
        model.points = rig
            .rotor
            .stations
            .iter()
            .map(|s| Point {
                name: s.label.clone().unwrap_or_default(),
                station: s.number,
            })
            .collect();
        model.location_points = location_stations(spec)
            .into_iter()
            .map(|(l, station)| (l, station - 1))
            .collect();
        debug_assert_eq!(rotor.dof(0, Dof::Y), plane_dofs);
        model.set_channels(rig, |station| station - 1);
        model.add_supports(rig, supports, |station| station - 1);
        Ok(model)
    }

    /// The approximate three-mass model of section 3.2 (Table III), eq. 3.4–3.6, both planes.
    /// Coordinates `[x_l, x_m, x_r, y_l, y_m, y_r]`; the AMB sensor is collocated with the force.
    pub fn three_mass(rig: &Rig, supports: Supports) -> Result<Self, ModelError> {
        let t = rig
            .spec
            .three_mass
            .as_ref()
            .ok_or(ModelError::NoThreeMass)?;
        let plane_m = DMatrix::from_diagonal(&DVector::from_vec(vec![
            t.left_mass_kg,
            t.middle_mass_kg,
            t.right_mass_kg,
        ]));
        let chain = |k1: f64, k2: f64| {
            DMatrix::from_row_slice(3, 3, &[k1, -k1, 0.0, -k1, k1 + k2, -k2, 0.0, -k2, k2])
        };
        let plane_k = chain(
            t.left_shaft_stiffness_n_per_m,
            t.right_shaft_stiffness_n_per_m,
        );
        let plane_c = chain(
            t.left_shaft_damping_n_s_per_m,
            t.right_shaft_damping_n_s_per_m,
        );
        let total: f64 = t.left_mass_kg + t.middle_mass_kg + t.right_mass_kg;
        let rigid_plane = DMatrix::from_element(3, 1, 1.0 / total.sqrt());
        let names = ["left mass", "middle mass", "right mass"];
        let mut model = MechanicalModel {
            mass: block_diagonal(&plane_m),
            damping: block_diagonal(&plane_c),
            stiffness: block_diagonal(&plane_k),
            gyroscopic: DMatrix::zeros(6, 6),
            translation: DMatrix::identity(6, 6),
            points: names
                .iter()
                .enumerate()
                .map(|(i, n)| Point {
                    name: (*n).to_owned(),
                    station: i + 1,
                })
                .collect(),
            location_points: vec![
                (Location::Bushing, 0),
                (Location::Unbalance, 1),
                (Location::DiskProbe, 1),
                (Location::AmbSensor, 2),
                (Location::AmbForce, 2),
                (Location::Touchdown, 2),
            ],
            sensors: Vec::new(),
            axes: Vec::new(),
            touchdowns: Vec::new(),
            rigid_modes: block_diagonal_rect(&rigid_plane),
            gravity_load_per_m_per_s2: DVector::from_vec(vec![
                0.0,
                0.0,
                0.0,
                -t.left_mass_kg,
                -t.middle_mass_kg,
                -t.right_mass_kg,
            ]),
            description: "three-mass model (Table III), 6 DOF".to_owned(),
        };
        // Each station acts on the nearest mass along the shaft (the masses sit at the first
        // linear bearing, the first unbalance and the first AMB's force centre): the AMB
        // sensors on the right mass, collocated, as in the thesis.
        let nearest = crate::station_force::nearest_mass(rig, &model);
        model.set_channels(rig, |station| nearest[station - 1]);
        for axis in [Axis::X, Axis::Y] {
            if supports != Supports::FreeFree {
                // Table III has one bushing value for both axes.
                model.add_spring(
                    Location::Bushing,
                    axis,
                    t.bushing_stiffness_n_per_m,
                    t.bushing_damping_n_s_per_m,
                )?;
            }
            if supports == Supports::Supported {
                if let Some(a) = rig.spec.amb(0) {
                    model.add_spring(
                        Location::AmbForce,
                        axis,
                        a.position_stiffness_n_per_m,
                        0.0,
                    )?;
                }
            }
        }
        Ok(model)
    }
}

/// The stations of the named [`Location`]s the rig has: the first linear bearing, the first
/// unbalance, the first AMB's force centre, its first sensor and touchdown bearing, and the
/// first sensor of no AMB (the thesis's disk probes).
pub(crate) fn location_stations(spec: &crate::rig::RigSpec) -> Vec<(Location, usize)> {
    let mut v = Vec::new();
    if let Some(b) = spec.linear_bearings().next() {
        v.push((Location::Bushing, b.station));
    }
    if let Some(u) = spec.unbalance.first() {
        v.push((Location::Unbalance, u.station));
    }
    let amb_sensors: Vec<&str> = spec
        .ambs()
        .flat_map(|a| a.sensors.iter().map(String::as_str))
        .collect();
    if let Some(s) = spec
        .sensor
        .iter()
        .find(|s| !amb_sensors.contains(&s.name.as_str()))
    {
        v.push((Location::DiskProbe, s.station));
    }
    if let Some(a) = spec.amb(0) {
        if let Some(s) = a.sensors.first().and_then(|n| spec.sensor_named(n)) {
            v.push((Location::AmbSensor, s.station));
        }
        v.push((Location::AmbForce, a.force_station));
        if let Some(t) = spec.touchdown.iter().find(|t| t.bearing == a.name) {
            v.push((Location::Touchdown, t.station));
        }
    }
    v
}

/// One plane's translation DOF of every station where a force acts or a sensor reads (bearings,
/// sensors, touchdown bearings, unbalances), each once: where the residual-flexibility
/// modes attach.
fn attachment_dofs(spec: &crate::rig::RigSpec) -> Vec<usize> {
    let mut stations: Vec<usize> = spec.station_keys().into_iter().map(|(_, s)| s).collect();
    stations.sort_unstable();
    stations.dedup();
    stations.into_iter().map(|s| 2 * (s - 1)).collect()
}

/// `[[a, 0], [0, a]]` for a rectangular `a`.
fn block_diagonal_rect(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (r, c) = a.shape();
    let mut m = DMatrix::zeros(2 * r, 2 * c);
    m.view_mut((0, 0), (r, c)).copy_from(a);
    m.view_mut((r, c), (r, c)).copy_from(a);
    m
}
