//! rotorhil-rt: everything around the plant step that is not physics — which command the step
//! gets (lockstep with a delay of `d` steps), what a bad command does (counted, last good one
//! held), what a run measures (statistics, a digest of every sensor frame), and the bridge from
//! controller files to the reference controller.
//!
//! The plant itself stays in `rotorhil-plant`; nothing here reaches inside its step.

pub mod cli_values;
pub mod command_check;
pub mod control;
pub mod controller_bridge;
pub mod digest;
pub mod fault_clears;
pub mod histogram_log;
pub mod histograms;
pub mod hlog_read;
pub mod keyframe;
pub mod link_faults;
pub mod lockstep;
pub mod loop_log;
pub mod manifest_json;
pub mod output_file;
pub mod pacing;
pub mod peer_wait;
pub mod realtime;
pub mod rt_setup;
pub mod sensitivity;
pub mod sensor_planes;
pub mod sine_sweep;
pub mod stats;
pub mod timeline;
pub mod unbalance_run;
pub mod wire;
