//! What every measurement of the bench shares: histograms and their lines, per-run prefixes,
//! CPU placement, and children that are killed when a measurement ends.

use std::process::{Child, Command};

use anyhow::bail;
use hdrhistogram::Histogram;

pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds")
}

pub fn print_line(name: &str, h: &Histogram<u64>) {
    println!(
        "{name:<44} p50 {:>7.2} µs  p90 {:>7.2} µs  p99 {:>7.2} µs  p99.9 {:>8.2} µs  max {:>9.2} µs",
        h.value_at_quantile(0.5) as f64 / 1e3,
        h.value_at_quantile(0.9) as f64 / 1e3,
        h.value_at_quantile(0.99) as f64 / 1e3,
        h.value_at_quantile(0.999) as f64 / 1e3,
        h.max() as f64 / 1e3
    );
}

/// An iceoryx2 prefix of this bench process.
pub fn prefix(tag: &str) -> String {
    format!("rtbench{}{tag}", std::process::id())
}

/// The machine's load, printed beside every set of figures.
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// CPUs of this process and of the process it measures against.
#[derive(Debug, Clone, Copy)]
pub struct Pin {
    pub own: usize,
    pub child: usize,
}

impl Pin {
    /// Pins the calling thread to `cpu`.
    pub fn cpu(&self, cpu: usize) -> anyhow::Result<()> {
        if !core_affinity::set_for_current(core_affinity::CoreId { id: cpu }) {
            bail!("--pin: the OS refused to pin this process to CPU {cpu}");
        }
        Ok(())
    }

    /// Spawns `cmd` on the child's CPU (a child inherits the affinity of the thread that forks it).
    pub fn spawn(pin: Option<Pin>, cmd: &mut Command) -> anyhow::Result<Child> {
        let Some(p) = pin else {
            return Ok(cmd.spawn()?);
        };
        p.cpu(p.child)?;
        let child = cmd.spawn();
        p.cpu(p.own)?;
        Ok(child?)
    }
}

pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
