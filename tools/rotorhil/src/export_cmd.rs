//! `rotorhil export FILE --csv`: a recording as one CSV row per step, for spreadsheets.
//!
//! Streamed: each step is read from the recording and written out before the next is read,
//! so a recording of any length exports in the memory of one MCAP chunk.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use rotorhil_protocol::v2::{name_str, Manifest};
use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};
use rotorhil_record::{RecordingReader, Step};

#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// A recording written by `rotorhild --record`.
    pub file: PathBuf,
    /// Write CSV (the only format so far; required, so a later one does not change the meaning).
    #[arg(long, required = true)]
    pub csv: bool,
    /// Also the plant state (one column per state), at the steps the recording carries it
    /// (every `state_every_steps`: `rotorhild --record-state-every-steps`), empty elsewhere.
    #[arg(long)]
    pub state: bool,
    /// Write here instead of standard output (created owner-only, never through a symlink).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Creates (or truncates) `path` for writing without following a symlink at its last
/// component, owner read/write only when it is new: an export never writes through a link
/// someone else planted, nor leaves the data readable by other users.
fn create_private(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
}

/// The CSV header of a recording's manifest: every sensor channel's value and code and every
/// axis's current, by name (`amb_x_m`, `amb_x_code`, `coil_current_amb_x_a` on the RK-4 rig).
fn header(m: &Manifest) -> String {
    let mut h = vec!["step".to_owned(), "time_s".to_owned()];
    let sensors: Vec<&str> = m.sensors().iter().map(|c| name_str(&c.name)).collect();
    h.extend(sensors.iter().map(|n| format!("{n}_m")));
    h.extend(sensors.iter().map(|n| format!("{n}_code")));
    h.extend(
        m.axes()
            .iter()
            .map(|a| format!("coil_current_{}_a", name_str(&a.name))),
    );
    h.extend(["speed_rpm", "rotor_angle_rad", "in_contact", "amb_enabled"].map(str::to_owned));
    h.extend(
        m.axes()
            .iter()
            .map(|a| format!("command_{}_a", name_str(&a.name))),
    );
    h.extend(["injected_axis", "injected_a"].map(str::to_owned));
    h.join(",")
}

/// One CSV row; `state_columns` is the number of state columns asked for (0: none), left empty
/// on a step that carries no state; `axes` the manifest's axis names (the injected axis is
/// written by name).
fn row(w: &mut dyn Write, step: &Step, state_columns: usize, axes: &[&str]) -> std::io::Result<()> {
    let (s, c) = (&step.sensor, &step.command);
    write!(w, "{},{}", s.step, s.sim_time_ns as f64 * 1e-9)?;
    for v in s.sensors_m() {
        write!(w, ",{v}")?;
    }
    for v in s.codes() {
        write!(w, ",{v}")?;
    }
    for v in s.currents_a() {
        write!(w, ",{v}")?;
    }
    write!(
        w,
        ",{},{},{},{}",
        s.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
        s.rotor_angle_rad,
        u8::from(s.status & STATUS_IN_CONTACT != 0),
        u8::from(s.status & STATUS_AMB_ENABLED != 0),
    )?;
    for v in &c.current_a {
        write!(w, ",{v}")?;
    }
    write!(
        w,
        ",{},{}",
        // The reader checked the index against the manifest.
        axes.get(c.injected_axis as usize).copied().unwrap_or("?"),
        c.injected_a
    )?;
    match &step.state {
        Some(x) => {
            for v in &x.x {
                write!(w, ",{v}")?;
            }
        }
        None => {
            for _ in 0..state_columns {
                write!(w, ",")?;
            }
        }
    }
    writeln!(w)
}

/// Writes straight to standard output or `--out` (not into `_out`: the CSV can be larger than
/// memory). A closed standard output (`| head`) ends the export quietly.
pub fn run(_out: &mut String, args: &ExportArgs) -> anyhow::Result<()> {
    let mut rec = RecordingReader::open(&args.file, args.state)?;
    let (sink, name): (Box<dyn Write>, String) = match &args.out {
        Some(p) => (
            Box::new(create_private(p).with_context(|| format!("creating {}", p.display()))?),
            p.display().to_string(),
        ),
        None => (
            Box::new(std::io::stdout().lock()),
            "standard output".to_owned(),
        ),
    };
    let mut w = std::io::BufWriter::with_capacity(1 << 16, sink);
    let written = (|| -> anyhow::Result<()> {
        let io = |e: std::io::Error| anyhow::Error::new(e).context(format!("writing {name}"));
        write!(w, "{}", header(rec.manifest())).map_err(io)?;
        if args.state {
            for i in 0..rec.info().state_count {
                write!(w, ",x{i}").map_err(io)?;
            }
        }
        writeln!(w).map_err(io)?;
        let state_columns = if args.state {
            rec.info().state_count
        } else {
            0
        };
        let axis_names: Vec<String> = rec
            .manifest()
            .axes()
            .iter()
            .map(|a| name_str(&a.name).to_owned())
            .collect();
        let axes: Vec<&str> = axis_names.iter().map(String::as_str).collect();
        while let Some(step) = rec.next_step()? {
            row(&mut w, &step, state_columns, &axes).map_err(io)?;
        }
        w.flush().map_err(io)
    })();
    match written {
        Err(e)
            if args.out.is_none()
                && e.downcast_ref::<std::io::Error>()
                    .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            Ok(())
        }
        Err(e) if args.out.is_some() => {
            Err(e.context(format!("the export stopped; {} is incomplete", name)))
        }
        other => other,
    }
}
