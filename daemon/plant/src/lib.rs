//! rotorhil-plant: the plant model of the rotorhil HIL simulator, a pure library.
//!
//! From the rig data (`config/`) to models: the rotor file ([`rotor_file`]), Timoshenko beam
//! elements ([`beam`]) assembled into the free-free rotor ([`rotor`]), its modes ([`modal`]),
//! the mechanical model with supports, full-order or reduced, and the three-mass model
//! ([`mechanical`]), state-space assembly in open and closed loop ([`lti`]), and the analyses
//! built on it ([`modes`], [`campbell`]). Nothing here reads a clock or does I/O beyond loading
//! the files it is asked to load.

pub mod beam;
pub mod bounded_read;
pub mod bounds;
pub mod campbell;
pub mod controller_spec;
pub mod discrete;
pub mod discrete_loop;
pub mod eigen;
pub mod fault;
pub mod fault_names;
pub mod iso;
pub mod keyframe;
pub mod lti;
pub mod manifest;
pub mod mechanical;
pub mod modal;
pub mod modes;
pub mod plant;
pub mod plant_faults;
pub mod residual;
pub mod rig;
pub mod rig_keys;
pub mod rig_layout;
pub mod rig_rotor;
pub mod rotor;
pub mod rotor_file;
pub mod station_force;
pub mod step_lti;
pub mod tune;
pub mod unbalance;
