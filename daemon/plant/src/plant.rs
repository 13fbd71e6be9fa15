//! The plant the daemon steps: the linear part (rotor, bushing, linear AMB, amplifier) by exact
//! zero-order hold on a speed grid, and every nonlinear or external force held over the step:
//! the disk unbalance, gravity, the eq. 2.1 force law, and the touchdown bearing, sub-stepped
//! while in contact. Amplifier limits clamp the coil currents; sensors add gain, offset, seeded
//! noise and ADC quantisation. Sensor, amplifier/AMB and mechanical faults
//! ([`Plant::apply_fault`]) act inside [`Plant::sense`] and [`Plant::step`]; with none active
//! both give exactly the bits they gave before faults existed (pinned by
//! `tests/tests/plant_faults_pinned.rs`).
//!
//! [`Plant::step`] is allocation-free, reads no clock and does no I/O: the state after `k`
//! steps is a pure function of the rig, the initial state and the commands, bit for bit.

use nalgebra::{DMatrix, DVector};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

use crate::campbell::RAD_PER_S_PER_RPM;
use crate::discrete::mat_vec;
use crate::fault::{Fault, FaultNames, FaultTarget};
use crate::lti::{Lti, LtiError};
use crate::mechanical::Axis;
use crate::mechanical::{MechanicalModel, ModelError, Supports};
use crate::plant_faults::{ActiveFault, MagnetFaults, PlantFaults};
use crate::rig::{AmbForceModel, Rig, Sensor};
use crate::station_force::StationKicks;
use crate::step_lti::StepLayout;
use crate::unbalance::{RotorAngle, Unbalance};
use rotorhil_protocol::v2;
use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

/// Why a plant could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Lti(#[from] LtiError),
    /// The rig's channel layout is not the one this version's time-domain plant steps.
    #[error("{source_name}: {message}")]
    Layout {
        source_name: String,
        message: String,
    },
}

/// Exact ZOH matrices at the speeds of a uniform grid.
#[derive(Debug, Clone, PartialEq)]
struct SpeedGrid {
    step_rad_per_s: f64,
    phi: Vec<DMatrix<f64>>,
    gamma: Vec<DMatrix<f64>>,
}

impl SpeedGrid {
    fn new(lti: &Lti, step_s: f64, max_rad_per_s: f64, grid_rad_per_s: f64) -> Self {
        let count = (max_rad_per_s / grid_rad_per_s).ceil() as usize + 1;
        let (mut phi, mut gamma) = (Vec::with_capacity(count), Vec::with_capacity(count));
        for i in 0..count {
            let d = crate::discrete::DiscretePlant::zoh(lti, i as f64 * grid_rad_per_s, step_s);
            phi.push(d.phi);
            gamma.push(d.gamma);
        }
        SpeedGrid {
            step_rad_per_s: grid_rad_per_s,
            phi,
            gamma,
        }
    }

    /// The grid cell and blend weight of a speed (clamped to the grid).
    fn locate(&self, speed_rad_per_s: f64) -> (usize, f64) {
        let last = self.phi.len() - 1;
        let s = clamp_no_panic(speed_rad_per_s / self.step_rad_per_s, 0.0, last as f64);
        // A NaN speed reads as the grid's first cell (`NaN as usize` is 0); the NaN then shows
        // in the state, where the loop detects it.
        let i = (s.floor() as usize).min(last);
        let w = s - i as f64;
        (i, if w > 0.0 && i < last { w } else { 0.0 })
    }

    /// `next = Φ(Ω) x + Γ(Ω) u`, blending the two neighbouring grid speeds (no allocation).
    fn advance(
        &self,
        speed: f64,
        x: &DVector<f64>,
        u: &DVector<f64>,
        next: &mut DVector<f64>,
        tmp: &mut DVector<f64>,
    ) {
        let (i, w) = self.locate(speed);
        let (x, u) = (x.as_slice(), u.as_slice());
        mat_vec(
            next.as_mut_slice(),
            &self.phi[i],
            x,
            Some((&self.gamma[i], u)),
        );
        if w > 0.0 {
            mat_vec(
                tmp.as_mut_slice(),
                &self.phi[i + 1],
                x,
                Some((&self.gamma[i + 1], u)),
            );
            // nalgebra's `scale_mut(1 − w)` then `axpy(w, tmp, 1)`, the same bits.
            let keep = 1.0 - w;
            for (n, t) in next.iter_mut().zip(tmp.iter()) {
                *n = w * t + *n * keep;
            }
        }
    }
}

/// Most AMB current axes a plant steps: the protocol frame's [`v2::MAX_AXES`].
pub const MAX_AXES: usize = v2::MAX_AXES;

/// The coil-current command of every AMB axis (A, axis order of the rig and its manifest),
/// applied over one step; axes the rig does not have are ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    pub current_a: [f64; MAX_AXES],
}

impl Command {
    /// The command of the first two axes (the RK-4 rig's x and y), the others 0.
    pub fn xy(current_x_a: f64, current_y_a: f64) -> Self {
        Command::from_currents(&[current_x_a, current_y_a])
    }

    /// The command of per-axis currents in axis order; missing axes are 0, extra ones dropped.
    pub fn from_currents(currents_a: &[f64]) -> Self {
        let mut c = Command::default();
        for (o, &i) in c.current_a.iter_mut().zip(currents_a) {
            *o = i;
        }
        c
    }
}

/// A sampled sensor value: the converter's code and the displacement it stands for.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    pub code: i32,
    pub value_m: f64,
}

/// A speed ramp toward a set-point at a constant acceleration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpeedRamp {
    pub target_rad_per_s: f64,
    pub accel_rad_per_s2: f64,
}

/// Everything that changes from step to step.
#[derive(Debug, Clone)]
pub struct PlantState {
    /// Step counter `k`; the state is at `t_k = k · step_ns`.
    pub step: u64,
    /// Linear state `[q, q̇, i_0 … i_{A−1}]` (one amplifier current per AMB axis).
    pub x: DVector<f64>,
    pub rotor: RotorAngle,
    pub ramp: Option<SpeedRamp>,
    pub amb_enabled: bool,
    pub unbalance: Unbalance,
    /// How many times the rotor has come into touchdown contact.
    pub touchdown_contacts: u64,
    pub in_contact: bool,
    pub(crate) rng: ChaCha8Rng,
    /// The active sensor, amplifier and mechanical faults (see [`crate::plant_faults`]).
    pub(crate) faults: PlantFaults,
    u: DVector<f64>,
    y: DVector<f64>,
    /// What `y = C x` was computed from: the plant (see [`Plant::id`]) and the exact bits of
    /// `x` then. The step reuses the sense's `y` when both still match (the loop senses and
    /// steps the same `x`), and recomputes it otherwise, so a caller that changes `x` in
    /// between (or steps the state with another plant) still gets `C x` of the `x` it stepped.
    y_of: Option<u64>,
    y_of_x: DVector<f64>,
    next: DVector<f64>,
    tmp: DVector<f64>,
}

impl PlantState {
    /// The active plant faults (read only: [`Plant::apply_fault`] and
    /// [`Plant::clear_faults`] change them).
    pub fn faults(&self) -> &PlantFaults {
        &self.faults
    }

    /// Whether the AMB acts: switched on and its amplifiers powered (a
    /// [`Fault::PowerLoss`] turns it off until cleared, whatever `amb_enabled` says).
    pub fn amb_effective(&self) -> bool {
        self.amb_enabled && !self.faults.power_lost()
    }

    /// Forgets which `x` the output `y = C x` was computed from: the next sense or step
    /// recomputes it (the same bits from the same `x`).
    pub(crate) fn invalidate_output(&mut self) {
        self.y_of = None;
    }
}

/// The eq. 2.1 force law's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ForceLaw {
    /// `μ₀ N² A_g cos α / 4` (N·m²/A²).
    factor: f64,
    gap_m: f64,
    bias_a: f64,
}

impl ForceLaw {
    /// Force of one axis's opposed pair at displacement `x` with control current `ic`; coil
    /// currents `I_b ± I_c` never go negative, and the gap is kept above 1 % of nominal so a
    /// rotor far outside the touchdown clearance cannot divide by zero.
    fn force_n(&self, x: f64, ic: f64) -> f64 {
        let top = (self.bias_a + ic).max(0.0);
        let bottom = (self.bias_a - ic).max(0.0);
        let g_top = (self.gap_m - x).max(0.01 * self.gap_m);
        let g_bottom = (self.gap_m + x).max(0.01 * self.gap_m);
        self.factor * (top * top / (g_top * g_top) - bottom * bottom / (g_bottom * g_bottom))
    }

    /// [`ForceLaw::force_n`] of a faulted magnet: an open coil carries no current, a lost bias
    /// leaves only `±I_c` (each coil still never negative). Kept apart from the healthy law so
    /// that a healthy axis keeps its bits.
    fn faulted_force_n(&self, x: f64, ic: f64, m: MagnetFaults) -> f64 {
        let bias = if m.bias_lost { 0.0 } else { self.bias_a };
        let top = if m.open[0] { 0.0 } else { (bias + ic).max(0.0) };
        let bottom = if m.open[1] { 0.0 } else { (bias - ic).max(0.0) };
        let g_top = (self.gap_m - x).max(0.01 * self.gap_m);
        let g_bottom = (self.gap_m + x).max(0.01 * self.gap_m);
        self.factor * (top * top / (g_top * g_top) - bottom * bottom / (g_bottom * g_bottom))
    }
}

/// One AMB axis as the step sees it: its magnet's force law and linear constants, and the
/// amplifier that drives it (every axis of an AMB has its AMB's values).
#[derive(Debug, Clone, PartialEq)]
struct AxisModel {
    force_law: ForceLaw,
    position_stiffness_n_per_m: f64,
    /// The linear model's `K_i` (the rig's stated value, not eq. 2.5's).
    current_stiffness_n_per_a: f64,
    /// The amplifier's own ZOH factor `a₀ = e^{−ω₀T}` (for the bandwidth fault).
    amplifier_pole_factor: f64,
    /// Largest control current: each coil stays within `[0, limit]`, so `|i_c| ≤ limit − I_b`.
    max_control_current_a: f64,
    bias_a: f64,
    supply_v: f64,
    resistance_ohm: f64,
    inductance_h: f64,
}

impl AxisModel {
    fn of(amb: &crate::rig::Amb, step_s: f64) -> Self {
        let amplifier = &amb.amplifier;
        let mu0 = 4.0e-7 * std::f64::consts::PI;
        AxisModel {
            force_law: ForceLaw {
                factor: mu0
                    * f64::from(amb.coil_turns).powi(2)
                    * amb.pole_area_m2
                    * amb.pole_angle_deg.to_radians().cos()
                    / 4.0,
                gap_m: amb.nominal_gap_m,
                bias_a: amb.bias_current_a,
            },
            position_stiffness_n_per_m: amb.position_stiffness_n_per_m,
            current_stiffness_n_per_a: amb.current_stiffness_n_per_a,
            amplifier_pole_factor: (-std::f64::consts::TAU * amplifier.bandwidth_hz * step_s).exp(),
            max_control_current_a: amplifier.current_limit_a - amb.bias_current_a,
            bias_a: amb.bias_current_a,
            supply_v: amplifier.supply_voltage_v,
            resistance_ohm: amplifier.coil_resistance_ohm,
            inductance_h: amplifier.coil_inductance_h,
        }
    }

    /// The AMB force input of a linear-mode axis with a faulted magnet: the eq. 2.1 force of
    /// the faulted magnet minus the linear force `K_i i − K_x x` the LTI applies itself.
    fn faulted_minus_linear_n(&self, p: f64, i: f64, m: MagnetFaults) -> f64 {
        self.force_law.faulted_force_n(p, i, m)
            - (self.current_stiffness_n_per_a * i - self.position_stiffness_n_per_m * p)
    }
}

/// One touchdown bearing as the contact model sees it.
#[derive(Debug, Clone, PartialEq)]
struct TouchdownModel {
    bearing: crate::rig::Touchdown,
    shaft_radius_m: f64,
}

/// The plant of one rig (see the module docs).
#[derive(Debug, Clone)]
pub struct Plant {
    pub step_ns: u64,
    pub step_s: f64,
    grid: SpeedGrid,
    sub_grid: SpeedGrid,
    substeps: u32,
    c: DMatrix<f64>,
    /// Where each input and output sits in the step model.
    layout: StepLayout,
    linear_amb: bool,
    /// Every AMB axis, in axis order.
    axes: Vec<AxisModel>,
    /// Kick vectors of every station (for the force faults).
    kicks: StationKicks,
    gravity_m_per_s2: f64,
    /// Every touchdown bearing, in rig order.
    touchdowns: Vec<TouchdownModel>,
    /// The sensors, in rig (and frame) order.
    sensors: Vec<Sensor>,
    /// The id of the rig's manifest, carried in every frame.
    manifest_id: u32,
    /// The manifest's channel and axis names, what a fault that reaches the plant unresolved
    /// is looked up in ([`Plant::apply_fault`]).
    fault_names: FaultNames,
    noise_seed: u64,
    max_speed_rad_per_s: f64,
    initial_unbalance: Unbalance,
    pub description: String,
    /// Distinct for every plant built (clones share it, and their `C`): which plant a state's
    /// cached output belongs to.
    id: u64,
}

/// The force model every AMB of the rig has (one plant steps one model), or the error.
fn force_model(rig: &Rig) -> Result<AmbForceModel, PlantError> {
    let layout = |message| PlantError::Layout {
        source_name: rig.source.clone(),
        message,
    };
    let mut models = rig.spec.ambs().map(|a| (a.name.as_str(), a.force_model));
    let (first_name, first) = models
        .next()
        .ok_or_else(|| layout("the rig has no AMB".to_owned()))?;
    if let Some((name, _)) = models.find(|(_, m)| *m != first) {
        return Err(layout(format!(
            "bearing {name:?} has another force_model than {first_name:?}: the time-domain \
             plant steps one AMB force model for all AMBs"
        )));
    }
    let (axes, sensors) = (rig.spec.amb_axes().len(), rig.spec.sensor_channels().len());
    if axes > MAX_AXES || sensors > v2::MAX_SENSORS {
        return Err(layout(format!(
            "{axes} AMB axes and {sensors} sensors: a frame carries at most {MAX_AXES} axes \
             and {} sensors",
            v2::MAX_SENSORS
        )));
    }
    Ok(first)
}

/// Source of [`Plant`] ids.
static NEXT_PLANT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Smallest sliding speed resolved by the friction law (m/s): below it friction is
/// proportional to the slip, which keeps the held contact force from chattering.
const FRICTION_SLIP_SCALE_M_PER_S: f64 = 1e-3;

impl Plant {
    /// Builds the plant of `rig` (reduced or full order as the rig says, or `full_order`): any
    /// layout whose AMBs share one force model and whose counts fit a frame (see
    /// `force_model`); another is refused with a message naming the bearing or the counts.
    pub fn new(rig: &Rig, full_order: bool) -> Result<Self, PlantError> {
        let spec = &rig.spec;
        let linear_amb = force_model(rig)? == AmbForceModel::Linear;
        let supports = if linear_amb {
            Supports::Supported
        } else {
            Supports::BushingOnly
        };
        let mech = MechanicalModel::finite_element(
            rig,
            supports,
            full_order || spec.reduction.full_order,
        )?;
        Self::from_mechanical(rig, &mech)
    }

    /// Builds the plant around a given mechanical model (FE or three-mass).
    pub fn from_mechanical(rig: &Rig, mech: &MechanicalModel) -> Result<Self, PlantError> {
        let spec = &rig.spec;
        let linear_amb = force_model(rig)? == AmbForceModel::Linear;
        let lti = Lti::for_step(mech, rig, linear_amb)?;
        let step_ns = spec.rig.time_step_ns;
        let step_s = step_ns as f64 * 1e-9;
        let max_speed = spec.plant.max_speed_rpm * RAD_PER_S_PER_RPM;
        let grid_step = spec.plant.speed_grid_step_rpm * RAD_PER_S_PER_RPM;
        let substeps = spec.plant.touchdown_substeps;
        let grid = SpeedGrid::new(&lti, step_s, max_speed, grid_step);
        let sub_grid = SpeedGrid::new(&lti, step_s / substeps as f64, max_speed, grid_step);
        let m_inv = mech
            .mass
            .clone()
            .try_inverse()
            .ok_or(LtiError::SingularMass)?;
        let ambs: Vec<&crate::rig::Amb> = spec.ambs().collect();
        let axes = spec
            .amb_axes()
            .iter()
            .map(|a| AxisModel::of(ambs[a.amb], step_s))
            .collect();
        let touchdowns = spec
            .touchdown
            .iter()
            .map(|t| TouchdownModel {
                bearing: t.clone(),
                shaft_radius_m: rig.rotor.stations[t.station - 1].outer_diameter_m / 2.0,
            })
            .collect();
        let initial_unbalance = spec.unbalance.first().map_or(
            Unbalance {
                magnitude_kg_m: 0.0,
                phase_rad: 0.0,
            },
            |u| Unbalance {
                magnitude_kg_m: u.magnitude_kg_m,
                phase_rad: u.phase_deg.to_radians(),
            },
        );
        Ok(Plant {
            kicks: StationKicks::new(rig, mech, &m_inv),
            step_ns,
            step_s,
            grid,
            sub_grid,
            substeps,
            c: lti.c.clone(),
            layout: StepLayout::of(mech),
            linear_amb,
            axes,
            gravity_m_per_s2: spec.rig.gravity_m_per_s2,
            touchdowns,
            sensors: spec.sensor.clone(),
            manifest_id: crate::manifest::manifest(rig).id,
            fault_names: FaultNames::of(&crate::manifest::manifest(rig)),
            noise_seed: spec.plant.noise_seed,
            max_speed_rad_per_s: max_speed,
            initial_unbalance,
            id: NEXT_PLANT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            description: format!(
                "{}; {} states; {} AMB",
                mech.description,
                lti.state_count(),
                if linear_amb { "linear" } else { "force-law" }
            ),
        })
    }

    /// Number of linear states.
    pub fn state_count(&self) -> usize {
        self.c.ncols()
    }

    /// The rotor at rest at the origin, spinning at `speed_rad_per_s`, AMB on.
    pub fn initial_state(&self, speed_rad_per_s: f64) -> PlantState {
        let n = self.state_count();
        PlantState {
            step: 0,
            x: DVector::zeros(n),
            rotor: RotorAngle::new(clamp_no_panic(
                speed_rad_per_s,
                0.0,
                self.max_speed_rad_per_s,
            )),
            ramp: None,
            amb_enabled: true,
            unbalance: self.initial_unbalance,
            touchdown_contacts: 0,
            in_contact: false,
            rng: ChaCha8Rng::seed_from_u64(self.noise_seed),
            faults: PlantFaults::new(self.noise_seed),
            u: DVector::zeros(self.layout.input_count()),
            y: DVector::zeros(self.c.nrows()),
            y_of: None,
            y_of_x: DVector::zeros(n),
            next: DVector::zeros(n),
            tmp: DVector::zeros(n),
        }
    }

    /// The state a keyframe holds ([`crate::keyframe`]), checked against this plant: the
    /// number of linear states, sensor channels and AMB axes, the noise generators' seeds (the
    /// rig's `plant.noise_seed`), the fault slots (each fault's channel or axis resolved
    /// against the rig's names) and the delay ring's shape. Resumed from it, the plant gives
    /// the bits it gave from that step on.
    pub fn restore_state(
        &self,
        kf: &crate::keyframe::PlantKeyframe,
    ) -> Result<PlantState, crate::keyframe::KeyframeError> {
        use crate::keyframe::{check_seed, KeyframeError};
        let n = self.state_count();
        if kf.x.len() != n {
            return Err(KeyframeError::new(
                kf.step,
                format!("{} linear states, the plant has {n}", kf.x.len()),
            ));
        }
        check_seed(kf.step, "sensor noise", &kf.noise_rng, self.noise_seed)?;
        let mut state = self.initial_state(0.0);
        state.step = kf.step;
        state.x.as_mut_slice().copy_from_slice(&kf.x);
        state.rotor = RotorAngle {
            angle_rad: kf.angle_rad,
            speed_rad_per_s: kf.speed_rad_per_s,
        };
        state.ramp = kf.ramp;
        state.amb_enabled = kf.amb_enabled;
        state.unbalance = kf.unbalance;
        state.touchdown_contacts = kf.touchdown_contacts;
        state.in_contact = kf.in_contact;
        state.rng = kf.noise_rng.to_rng();
        state.faults = PlantFaults::from_keyframe(
            &kf.faults,
            &self.fault_names,
            self.layout.sensors,
            self.layout.axes,
            self.noise_seed,
        )
        .map_err(|what| KeyframeError::new(kf.step, what))?;
        state.invalidate_output();
        Ok(state)
    }

    /// Highest speed the grid covers (rad/s); set-points are clamped to it.
    pub fn max_speed_rad_per_s(&self) -> f64 {
        self.max_speed_rad_per_s
    }

    /// The manifest's channel and axis names (what an event's names resolve against).
    pub fn fault_names(&self) -> &FaultNames {
        &self.fault_names
    }

    /// `y = C x` into the state's output vector (nalgebra's `gemv` bits, see [`mat_vec`]);
    /// kept when it is already `C x` of this plant and these exact bits of `x` (comparing 30
    /// words costs a tenth of the product).
    fn output(&self, state: &mut PlantState) {
        let x = state.x.as_slice();
        let unchanged = state.y_of == Some(self.id)
            && x.iter()
                .zip(state.y_of_x.as_slice())
                .fold(0, |d, (a, b)| d | (a.to_bits() ^ b.to_bits()))
                == 0;
        if unchanged {
            return;
        }
        mat_vec(state.y.as_mut_slice(), &self.c, x, None);
        state.y_of_x.as_mut_slice().copy_from_slice(x);
        state.y_of = Some(self.id);
    }

    /// Samples the sensors at `t_k` (draws the noise of this step: call once per step) into
    /// `frame`, the protocol-2 frame in the rig's manifest order: step, time, counts, the
    /// manifest id, every sensor channel, every axis's coil current, speed, angle and the
    /// status bits of the plant (`STATUS_AMB_ENABLED` is [`PlantState::amb_effective`],
    /// `STATUS_IN_CONTACT`). `run_id`, the publish time and a transport's own status bits are
    /// the caller's and are left as they were. Sensor faults act here, so the frame, the
    /// digest and the recording show them (see [`crate::plant_faults`] for the pipeline); a
    /// channel without a fault reads exactly as before faults existed.
    pub fn sense_into(&self, state: &mut PlantState, frame: &mut v2::SensorFrame) {
        self.output(state);
        let l = &self.layout;
        let (k, t) = (state.step, self.step_s);
        for (ch, sensor) in self.sensors.iter().enumerate() {
            let d = state.y[l.sensor(ch)];
            let s = state.faults.sample(ch, sensor, d, k, t, &mut state.rng);
            frame.sensor_m[ch] = s.value_m;
            frame.sensor_code[ch] = s.code;
        }
        state.faults.end_sense();
        for (a, i) in frame.coil_current_a[..l.axes].iter_mut().enumerate() {
            *i = state.y[l.coil_current(a)];
        }
        let mut status = frame.status & !(STATUS_AMB_ENABLED | STATUS_IN_CONTACT);
        if state.amb_effective() {
            status |= STATUS_AMB_ENABLED;
        }
        if state.in_contact {
            status |= STATUS_IN_CONTACT;
        }
        frame.version = v2::PROTOCOL_VERSION;
        frame.status = status;
        frame.step = state.step;
        frame.sim_time_ns = state.step.wrapping_mul(self.step_ns);
        frame.sensor_count = l.sensors as u8;
        frame.axis_count = l.axes as u8;
        frame.manifest_id = self.manifest_id;
        frame.speed_rad_per_s = state.rotor.speed_rad_per_s;
        frame.rotor_angle_rad = state.rotor.angle_rad;
    }

    /// [`Plant::sense_into`] a fresh frame (`run_id` and the publish time 0).
    pub fn sense(&self, state: &mut PlantState) -> v2::SensorFrame {
        let mut frame = v2::SensorFrame::default();
        self.sense_into(state, &mut frame);
        frame
    }

    /// The number of sensor channels, AMB axes and touchdown bearings.
    pub fn layout(&self) -> StepLayout {
        self.layout
    }

    /// The force each AMB axis exerts on the rotor along its direction (N, axis order), as the
    /// next step will hold it: the linear model's `K_i i − K_x x` or the eq. 2.1 law, with the
    /// magnet faults; 0 while the AMB is off. For reports and tests (allocates).
    pub fn amb_force_n(&self, state: &PlantState) -> Vec<f64> {
        let l = &self.layout;
        if !state.amb_effective() {
            return vec![0.0; l.axes];
        }
        let row = |r: usize| self.c.row(r).dot(&state.x.transpose());
        self.axes
            .iter()
            .enumerate()
            .map(|(k, ax)| {
                let (p, i) = (row(l.amb_force_position(k)), row(l.coil_current(k)));
                let m = state.faults.magnet(k);
                if m.any() {
                    ax.force_law.faulted_force_n(p, i, m)
                } else if self.linear_amb {
                    ax.current_stiffness_n_per_a * i - ax.position_stiffness_n_per_m * p
                } else {
                    ax.force_law.force_n(p, i)
                }
            })
            .collect()
    }

    /// True displacements (m) without sensor effects: every sensor channel along its direction
    /// (rig order), then every touchdown bearing's x and y. On the RK-4 rig: AMB sensor x, y,
    /// disk x, y, touchdown x, y. For reports and tests (allocates).
    pub fn displacements(&self, state: &PlantState) -> Vec<f64> {
        self.displacements_of(&state.x)
    }

    /// [`Plant::displacements`] of a linear state `x` (e.g. one read back from a recording).
    /// A state of the wrong length gives NaNs.
    pub fn displacements_of(&self, x: &DVector<f64>) -> Vec<f64> {
        let l = &self.layout;
        let count = l.sensors + 2 * l.touchdowns;
        if x.len() != self.state_count() {
            return vec![f64::NAN; count];
        }
        let row = |r: usize| self.c.row(r).dot(&x.transpose());
        let mut v: Vec<f64> = (0..l.sensors).map(|k| row(l.sensor(k))).collect();
        for t in 0..l.touchdowns {
            v.extend([Axis::X, Axis::Y].map(|a| row(l.touchdown_position(t, a))));
        }
        v
    }

    /// Integrates one step `[t_k, t_k+1)` with `command` held. Non-finite commands must be
    /// filtered by the caller (the daemon counts and holds them); here they are treated as 0.
    pub fn step(&self, state: &mut PlantState, command: &Command) {
        if let Some(h) = state.faults.held_force() {
            // Trapezoidal kicks of a held force (see `crate::station_force`): half at its
            // first step, a full step's impulse at every boundary after.
            let w = if state.step == h.since_step { 0.5 } else { 1.0 } * self.step_s;
            self.kicks
                .kick(&mut state.x, h.station, w * h.force_x_n, w * h.force_y_n);
        }
        self.output(state);
        let accel = self.ramp_accel(state);
        let (mut fx, mut fy) = state.unbalance.force_n(&state.rotor, accel);
        if let Some(extra) = state.faults.extra_unbalance() {
            // The force is linear in the unbalance vector: adding forces adds the vectors.
            let (ex, ey) = extra.force_n(&state.rotor, accel);
            fx += ex;
            fy += ey;
        }
        let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
        let amb_on = state.amb_effective();
        let l = self.layout;
        let u = &mut state.u;
        u.fill(0.0);
        if amb_on {
            for k in 0..l.axes {
                u[l.current(k)] = finite_or_zero(command.current_a[k]);
            }
        }
        u[l.disk_force(Axis::X)] = fx;
        u[l.disk_force(Axis::Y)] = fy;
        u[l.gravity()] = self.gravity_m_per_s2;
        let mut coil_a = [0.0; MAX_AXES];
        for (k, i) in coil_a[..l.axes].iter_mut().enumerate() {
            *i = state.y[l.coil_current(k)];
        }
        let coil_a = &coil_a[..l.axes];
        if let Some(bw) = state.faults.bandwidth_hz() {
            self.lowered_bandwidth(u, &mut state.faults, coil_a, bw, amb_on);
        }
        for (k, (ax, &i)) in self.axes.iter().zip(coil_a).enumerate() {
            let p = state.y[l.amb_force_position(k)];
            let magnet = state.faults.magnet(k);
            let col = l.amb_force(k);
            if self.linear_amb {
                if !amb_on {
                    // The model's K_x spring exists only while the bias flows: cancel it.
                    u[col] = ax.position_stiffness_n_per_m * p;
                } else if magnet.any() {
                    u[col] = ax.faulted_minus_linear_n(p, i, magnet);
                }
            } else if amb_on {
                u[col] = if magnet.any() {
                    ax.force_law.faulted_force_n(p, i, magnet)
                } else {
                    ax.force_law.force_n(p, i)
                };
            }
        }

        let speed = state.rotor.speed_rad_per_s;
        let was_in_contact = state.in_contact;
        if self.near_contact(state) {
            for _ in 0..self.substeps {
                self.output(state);
                let mut touching = false;
                for t in 0..l.touchdowns {
                    let (tx, ty, touches) = self.contact_force(t, &state.y, speed);
                    touching |= touches;
                    state.u[l.touchdown_force(t, Axis::X)] = tx;
                    state.u[l.touchdown_force(t, Axis::Y)] = ty;
                }
                state.in_contact = touching;
                self.sub_grid
                    .advance(speed, &state.x, &state.u, &mut state.next, &mut state.tmp);
                std::mem::swap(&mut state.x, &mut state.next);
            }
        } else {
            state.in_contact = false;
            self.grid
                .advance(speed, &state.x, &state.u, &mut state.next, &mut state.tmp);
            std::mem::swap(&mut state.x, &mut state.next);
        }
        if state.in_contact && !was_in_contact {
            state.touchdown_contacts += 1;
        }
        self.limit_amplifier(state, coil_a, amb_on);
        state.rotor.advance(self.step_s, accel);
        if let Some(r) = state.ramp {
            let reached = (accel >= 0.0 && state.rotor.speed_rad_per_s >= r.target_rad_per_s)
                || (accel <= 0.0 && state.rotor.speed_rad_per_s <= r.target_rad_per_s);
            if reached {
                state.rotor.speed_rad_per_s = r.target_rad_per_s;
                state.ramp = None;
            }
        }
        state.step += 1;
    }

    /// Applies a sensor, amplifier or mechanical fault at the boundary before the next step
    /// (link faults are the loop's: ignored here). A fault of the same kind on the same channel
    /// or axis replaces the one there. Parameters are the caller's to check
    /// ([`Fault::validate`]); a bad one never panics here (a station outside the rotor does
    /// nothing, a non-finite value shows as a non-finite state that the loop reports).
    ///
    /// What each does (see also [`crate::plant_faults`] and [`crate::station_force`]):
    /// - sensor faults: in [`Plant::sense`];
    /// - power loss: every coil to zero as with `amb_enabled = false`, the frame's
    ///   `amb_enabled` false, until cleared;
    /// - current limit: the coil limit `limit_amplifier` clamps to (control current within
    ///   `±(limit − I_b)`, none left for a limit below the bias; the bias itself is not
    ///   clipped by either AMB model);
    /// - bandwidth: the sampled coil current follows a first-order lag at the new bandwidth
    ///   exactly at the samples (the amplifier is driven with the command that makes its own
    ///   ZOH response land on the lag; see `Plant::lowered_bandwidth`);
    /// - open coil, bias loss: the magnet follows eq. 2.1 with that coil's current (or the
    ///   bias) at 0. In force-law mode that is the law the plant steps anyway. The linear mode
    ///   has `K_i i − K_x x` inside its LTI (`K_x` the AMB spring of the supported model,
    ///   `K_i` the rig's stated 11.74 N/A and −2.1e4 N/m; eq. 2.5/2.6 with Table II give
    ///   about 11.4 N/A and −1.4e4 N/m): on a faulted axis the step adds
    ///   `F_eq2.1,faulted − (K_i i − K_x x)` through the AMB force input, held over the step
    ///   like every force input, so that axis follows the faulted law from the rig's Table II
    ///   data; the healthy axis keeps the linear model;
    /// - impulse: one velocity kick now; held force: kicks each step; unbalance change: an
    ///   extra unbalance added as a vector to the present one (a later `set_unbalance` changes
    ///   the present one and keeps the extra).
    pub fn apply_fault(&self, state: &mut PlantState, fault: &Fault) {
        if fault.is_link() {
            return;
        }
        // Every way a fault arrives resolves its channel or axis ([`Fault::resolve`]); one
        // that did not (a test, a replayed event) is looked up here, without allocating. A
        // name the rig does not have does nothing, like a station outside the rotor.
        let mut fault = *fault;
        if !fault.resolve_quietly(&self.fault_names) {
            return;
        }
        let fault = &fault;
        if let Fault::ForceImpulse {
            station,
            impulse_x_n_s,
            impulse_y_n_s,
        } = *fault
        {
            self.kicks
                .kick(&mut state.x, station, impulse_x_n_s, impulse_y_n_s);
            return;
        }
        if let Fault::AmplifierBandwidth { .. } = fault {
            if state.faults.bandwidth_hz().is_none() {
                // The lag starts from the current that flows now: no jump.
                let first = self.state_count() - self.layout.axes;
                let currents = &state.x.as_slice()[first..];
                for (d, &i) in state.faults.desired_current_a.iter_mut().zip(currents) {
                    *d = i;
                }
            }
        }
        if let Some(old) = state.faults.insert(*fault, state.step) {
            self.fault_ended(state, old);
        }
    }

    /// Clears the plant faults `target` names ([`FaultTarget::matches`]; `all` clears every
    /// plant fault, link kinds are the loop's). A held force ends with its last half kick;
    /// the unbalance change removes only the extra unbalance.
    pub fn clear_faults(&self, state: &mut PlantState, target: &FaultTarget) {
        let mut target = *target;
        if !target.resolve_quietly(&self.fault_names) {
            return;
        }
        let target = &target;
        let mut ended: Option<ActiveFault> = None;
        state.faults.remove_matching(target, |a| {
            if matches!(a.fault, Fault::ForceStep { .. }) {
                ended = Some(a);
            }
        });
        if let Some(a) = ended {
            self.fault_ended(state, a);
        }
    }

    /// What a fault leaves behind when it ends (cleared or replaced): a held force's last
    /// half kick, unless it never acted over a step.
    fn fault_ended(&self, state: &mut PlantState, ended: ActiveFault) {
        if let Fault::ForceStep {
            station,
            force_x_n,
            force_y_n,
        } = ended.fault
        {
            if state.step > ended.since_step {
                let w = 0.5 * self.step_s;
                self.kicks
                    .kick(&mut state.x, station, w * force_x_n, w * force_y_n);
            }
        }
    }

    /// The bandwidth fault: the sampled coil current follows a first-order lag at the new
    /// bandwidth `ω₁` exactly at the samples. The desired current
    /// `i_d(k+1) = e^{−ω₁T} i_d(k) + (1 − e^{−ω₁T}) u_k` is kept per axis, and the amplifier
    /// (its own pole `ω₀`, ZOH factor `a₀`) is driven with `v_k = (i_d(k+1) − a₀ i_k)/(1 − a₀)`,
    /// so that `i_{k+1} = a₀ i_k + (1 − a₀) v_k = i_d(k+1)`; the limits still clamp after. With
    /// the AMB off the desired current is 0 (the coils carry none).
    fn lowered_bandwidth(
        &self,
        u: &mut DVector<f64>,
        faults: &mut PlantFaults,
        coil_a: &[f64],
        bandwidth_hz: f64,
        amb_on: bool,
    ) {
        if !amb_on {
            faults.desired_current_a = [0.0; MAX_AXES];
            return;
        }
        let a1 = (-std::f64::consts::TAU * bandwidth_hz * self.step_s).exp();
        for (k, &i) in coil_a.iter().enumerate() {
            let a0 = self.axes[k].amplifier_pole_factor;
            let col = self.layout.current(k);
            let d = a1 * faults.desired_current_a[k] + (1.0 - a1) * u[col];
            faults.desired_current_a[k] = d;
            u[col] = (d - a0 * i) / (1.0 - a0);
        }
    }

    /// Starts a ramp to `target_rad_per_s` (clamped to `[0, max]`) at `|accel|`; an
    /// acceleration of 0 or infinity jumps to the target at once.
    pub fn set_speed(&self, state: &mut PlantState, target_rad_per_s: f64, accel_rad_per_s2: f64) {
        let target = clamp_no_panic(target_rad_per_s, 0.0, self.max_speed_rad_per_s);
        let a = accel_rad_per_s2.abs();
        if a == 0.0 || !a.is_finite() {
            state.rotor.speed_rad_per_s = target;
            state.ramp = None;
        } else {
            let sign = if target >= state.rotor.speed_rad_per_s {
                1.0
            } else {
                -1.0
            };
            state.ramp = Some(SpeedRamp {
                target_rad_per_s: target,
                accel_rad_per_s2: sign * a,
            });
        }
    }

    /// The acceleration over this step, shortened so a ramp ends exactly on its target.
    fn ramp_accel(&self, state: &PlantState) -> f64 {
        match state.ramp {
            None => 0.0,
            Some(r) => {
                let remaining = r.target_rad_per_s - state.rotor.speed_rad_per_s;
                let full = r.accel_rad_per_s2 * self.step_s;
                if full.abs() >= remaining.abs() {
                    remaining / self.step_s
                } else {
                    r.accel_rad_per_s2
                }
            }
        }
    }

    /// Whether this step may touch: in contact now, or any touchdown bearing within one
    /// step's travel of it.
    fn near_contact(&self, state: &PlantState) -> bool {
        state.in_contact || (0..self.layout.touchdowns).any(|t| self.near_touchdown(t, &state.y))
    }

    /// Whether touchdown bearing `t` is within one step's travel of contact.
    fn near_touchdown(&self, t: usize, y: &DVector<f64>) -> bool {
        let l = &self.layout;
        let (x, yy) = (
            y[l.touchdown_position(t, Axis::X)],
            y[l.touchdown_position(t, Axis::Y)],
        );
        let (vx, vy) = (
            y[l.touchdown_velocity(t, Axis::X)],
            y[l.touchdown_velocity(t, Axis::Y)],
        );
        let clearance = self.touchdowns[t].bearing.radial_clearance_m;
        // `hypot(a, b) ≤ |a| + |b|`: with the sums below half the clearance (far more than
        // any rounding) the exact test below is false, and the two `hypot`s are skipped. A
        // NaN fails this comparison and takes the exact test, as before.
        let bound = (x.abs() + yy.abs()) + 2.0 * (vx.abs() + vy.abs()) * self.step_s;
        if bound < 0.5 * clearance {
            return false;
        }
        x.hypot(yy) + 2.0 * vx.hypot(vy) * self.step_s >= clearance
    }

    /// Contact force of touchdown bearing `t` on the rotor: a spring-damper normal force
    /// (never pulling) and Coulomb friction against the surface's slip, regularised below
    /// [`FRICTION_SLIP_SCALE_M_PER_S`].
    fn contact_force(&self, t: usize, y: &DVector<f64>, speed: f64) -> (f64, f64, bool) {
        let l = &self.layout;
        let (x, yy) = (
            y[l.touchdown_position(t, Axis::X)],
            y[l.touchdown_position(t, Axis::Y)],
        );
        let r = x.hypot(yy);
        let TouchdownModel {
            bearing: td,
            shaft_radius_m,
        } = &self.touchdowns[t];
        let penetration = r - td.radial_clearance_m;
        if penetration <= 0.0 || r == 0.0 {
            return (0.0, 0.0, false);
        }
        let (nx, ny) = (x / r, yy / r);
        let (vx, vy) = (
            y[l.touchdown_velocity(t, Axis::X)],
            y[l.touchdown_velocity(t, Axis::Y)],
        );
        let normal_speed = vx * nx + vy * ny;
        let normal = (td.contact_stiffness_n_per_m * penetration
            + td.contact_damping_n_s_per_m * normal_speed)
            .max(0.0);
        // Tangent in the direction of spin (x → y); the surface slips at whirl + spin speed.
        let (tx, ty) = (-ny, nx);
        let slip = vx * tx + vy * ty + speed * shaft_radius_m;
        let friction =
            -td.friction_coefficient * normal * (slip / FRICTION_SLIP_SCALE_M_PER_S).tanh();
        (
            -normal * nx + friction * tx,
            -normal * ny + friction * ty,
            true,
        )
    }

    /// Clamps the coil currents to the amplifiers: each coil within `[0, limit]`, and the
    /// change over the step within what the supply can drive through `R` and `L`.
    /// A lowered limit ([`Fault::CurrentLimit`]) replaces every amplifier's own.
    fn limit_amplifier(&self, state: &mut PlantState, coil_before_a: &[f64], amb_on: bool) {
        let first = self.state_count() - self.layout.axes;
        let limit = state.faults.current_limit_a();
        for (k, (ax, &before)) in self.axes.iter().zip(coil_before_a).enumerate() {
            let s = first + k;
            if !amb_on {
                state.x[s] = 0.0;
                continue;
            }
            let max_control = match limit {
                Some(limit) => (limit - ax.bias_a).max(0.0),
                None => ax.max_control_current_a,
            };
            let headroom_v =
                (ax.supply_v - ax.resistance_ohm * (ax.bias_a + before.abs())).max(0.0);
            let max_delta = headroom_v / ax.inductance_h * self.step_s;
            // `f64::clamp` panics on NaN bounds (a NaN current, or `inf − inf`): never here.
            let slewed = clamp_no_panic(state.x[s], before - max_delta, before + max_delta);
            state.x[s] = clamp_no_panic(slewed, -max_control, max_control);
        }
    }
}

/// `v` limited to `[lo, hi]` like `f64::clamp`, but never panicking: a NaN `v` stays NaN (so the
/// loop's finiteness check sees it) and a NaN or crossed bound leaves `v` unlimited on that
/// side. For ordinary values the result is `f64::clamp`'s, bit for bit.
pub(crate) fn clamp_no_panic(v: f64, lo: f64, hi: f64) -> f64 {
    if v < lo {
        lo
    } else if v > hi {
        hi
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_law_linearises_to_eq_2_5_and_2_6() {
        // dF/dI_c and -dF/dx at the origin are the eq. 2.5 / 2.6 values (≈ 11.4 N/A and
        // −1.4e4 N/m with Table II), within 1e-6 relative by central differences.
        let rig = Rig::builtin().expect("rig");
        let a = rig.spec.amb(0).expect("the built-in rig has an AMB");
        let law = ForceLaw {
            factor: 4.0e-7
                * std::f64::consts::PI
                * f64::from(a.coil_turns).powi(2)
                * a.pole_area_m2
                * a.pole_angle_deg.to_radians().cos()
                / 4.0,
            gap_m: a.nominal_gap_m,
            bias_a: a.bias_current_a,
        };
        let k0 = 4.0 * law.factor;
        let ki = k0 * a.bias_current_a / a.nominal_gap_m.powi(2);
        let kx = -k0 * a.bias_current_a.powi(2) / a.nominal_gap_m.powi(3);
        let (h, e) = (1e-6, 1e-9);
        let dfdi = (law.force_n(0.0, h) - law.force_n(0.0, -h)) / (2.0 * h);
        let dfdx = (law.force_n(e, 0.0) - law.force_n(-e, 0.0)) / (2.0 * e);
        assert!((dfdi - ki).abs() / ki < 1e-6, "{dfdi} vs {ki}");
        assert!((-dfdx - kx).abs() / kx.abs() < 1e-6, "{dfdx} vs {kx}");
        assert!(
            (ki - 11.4).abs() < 0.1 && (kx + 1.4e4).abs() < 0.1e4,
            "ki {ki}, kx {kx}"
        );
    }

    #[test]
    fn force_law_never_pulls_with_a_negative_coil_current() {
        // Beyond I_c = I_b the bottom coil is off (clamped at 0 A, not reversed): the force is
        // the top coil's alone.
        let law = ForceLaw {
            factor: 1e-6,
            gap_m: 4e-4,
            bias_a: 0.5,
        };
        let only_top = 1e-6 * 1.5f64.powi(2) / 4e-4f64.powi(2);
        assert!((law.force_n(0.0, 1.0) - only_top).abs() < 1e-12 * only_top);
        assert!((law.force_n(0.0, -1.0) + only_top).abs() < 1e-12 * only_top);
    }

    #[test]
    fn adc_quantises_and_clamps() {
        let s = Sensor {
            name: "amb_x".into(),
            angle_deg: 0.0,
            station: 26,
            gain: 1.0,
            offset_m: 0.0,
            noise_rms_m: 0.0,
            adc_bits: 16,
            adc_range_m: 1e-3,
        };
        use crate::plant_faults::convert;
        let lsb = 2e-3 / 65536.0;
        let r = convert(&s, 10.4 * lsb);
        assert_eq!(r.code, 10);
        assert_eq!(convert(&s, 1.0).code, 32767);
        assert_eq!(convert(&s, -1.0).code, -32768);
    }

    #[test]
    fn step_never_panics_on_a_non_finite_state() {
        // Was: `f64::clamp` with NaN bounds in the amplifier limit panicked (issue 9, item 1).
        let rig = Rig::builtin().expect("rig");
        let plant = Plant::new(&rig, false).expect("plant");
        let n = plant.state_count();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308] {
            for k in [0, n / 2, n - 2, n - 1] {
                let mut state = plant.initial_state(1000.0);
                state.x[k] = bad;
                let command = Command::xy(bad, -bad);
                for _ in 0..3 {
                    let _ = plant.sense(&mut state);
                    plant.step(&mut state, &command);
                }
            }
            let mut state = plant.initial_state(bad);
            plant.set_speed(&mut state, bad, bad);
            state.unbalance.magnitude_kg_m = bad;
            state.rotor.speed_rad_per_s = bad;
            for _ in 0..3 {
                let _ = plant.sense(&mut state);
                plant.step(&mut state, &Command::default());
            }
        }
    }
}
