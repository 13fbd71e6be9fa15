//! The bench run: every case in its own directory, lockstep cases in parallel on all cores,
//! real-time cases one at a time afterwards, each evaluated to a [`CaseResult`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use rotorhil_plant::rig::Rig;

use crate::cases::Case;
use crate::checks::{CheckSpec, Context};
use crate::evaluate::evaluate;
use crate::result::{CaseResult, Outcome};
use crate::rig_variant::write_variant_rig;
use crate::run::{run_case, Binaries, CaseRig};
use crate::scenario::Mode;

/// How to run the cases.
#[derive(Debug, Clone)]
pub struct Options {
    pub bins: Binaries,
    /// Each case gets `out/<case name>` (0700).
    pub out: PathBuf,
    /// Parallel lockstep cases.
    pub jobs: usize,
    pub bless: bool,
}

/// Runs every case and returns their results in the cases' order; `done` is called as each
/// finishes (for a progress bar).
pub fn run_all(
    cases: &[Case],
    opts: &Options,
    done: &(dyn Fn(&CaseResult) + Sync),
) -> anyhow::Result<Vec<CaseResult>> {
    crate::files::create_private_dir(&opts.out)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()?;
    let run = |(i, c): (usize, &Case)| {
        let r = run_one(c, i, opts);
        done(&r);
        (i, r)
    };
    let (lockstep, realtime): (Vec<_>, Vec<_>) = cases
        .iter()
        .enumerate()
        .partition(|(_, c)| c.scenario.mode == Mode::Lockstep);
    let mut results: Vec<(usize, CaseResult)> =
        pool.install(|| lockstep.into_par_iter().map(run).collect());
    results.extend(realtime.into_iter().map(run));
    results.sort_by_key(|(i, _)| *i);
    Ok(results.into_iter().map(|(_, r)| r).collect())
}

/// One case, never failing: anything that goes wrong is the case's `Error` outcome.
pub fn run_one(case: &Case, index: usize, opts: &Options) -> CaseResult {
    let t0 = Instant::now();
    let s = &case.scenario;
    let mut result = CaseResult {
        name: case.name.clone(),
        scenario_file: s.file.clone(),
        variant: case.variant_values(),
        controller: s.describe_controller(),
        expected_failure: s.expected_failure.clone(),
        outcome: Outcome::Error,
        error: None,
        wall_time_s: 0.0,
        checks: vec![],
        summary_json: None,
        sensor_digest: None,
    };
    match run_and_check(case, index, opts, &mut result) {
        Ok(()) => {
            let failed = result.checks.iter().any(|c| !c.passed);
            result.outcome = match (failed, s.expected_failure.is_some()) {
                (false, false) => Outcome::Pass,
                (true, false) => Outcome::Fail,
                (true, true) => Outcome::ExpectedFail,
                (false, true) => Outcome::UnexpectedPass,
            };
        }
        Err(e) => {
            result.outcome = Outcome::Error;
            result.error = Some(format!("{e:#}"));
        }
    }
    result.wall_time_s = t0.elapsed().as_secs_f64();
    result
}

fn run_and_check(
    case: &Case,
    index: usize,
    opts: &Options,
    result: &mut CaseResult,
) -> anyhow::Result<()> {
    let s = &case.scenario;
    let dir = opts.out.join(case.dir_name());
    crate::files::create_private_dir(&dir)?;
    let rig_path = write_variant_rig(s, &case.variant, &dir)?;
    let rig_path = rig_path.or_else(|| s.rig.clone());
    let rig = Rig::builtin_or_load(rig_path.as_deref())
        .map_err(|e| anyhow::anyhow!("{}: rig: {e}", s.file.display()))?;
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let touchdown_bearings: Vec<String> = rig
        .spec
        .touchdown
        .iter()
        .map(|t| t.bearing.clone())
        .collect();
    for (i, c) in s.checks.iter().enumerate() {
        c.check_signal(&manifest, &touchdown_bearings)
            .map_err(|e| anyhow::anyhow!("{}: [[check]] {}: {e}", s.file.display(), i + 1))?;
    }
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let steps = ((s.duration_s / step_s).round() as u64).max(1);
    // Short (iceoryx2 names are limited) and unique per process and case.
    let prefix = format!("rhb{}c{index}", std::process::id());
    let case_rig = CaseRig {
        name: rig.spec.rig.name.clone(),
        file: rig_path.clone(),
    };
    let files = run_case(case, &opts.bins, &dir, &case_rig, steps, &prefix)?;
    let summary: serde_json::Value = std::fs::read_to_string(&files.summary_json)
        .map_err(anyhow::Error::from)
        .and_then(|t| Ok(serde_json::from_str(&t)?))
        .map_err(|e| anyhow::anyhow!("{}: {e}", files.summary_json.display()))?;
    result.summary_json = Some(files.summary_json.clone());
    result.sensor_digest = summary
        .get("sensor_digest")
        .and_then(|v| v.as_str())
        .map(str::to_owned);
    let ctx = Context {
        // The run's length in whole steps, rounded back to the nanosecond so windows print as
        // typed (2.3 s, not 2.3000000000000003 s).
        duration_s: (steps as f64 * step_s * 1e9).round() / 1e9,
        step_s,
        // The smallest clearance: `touchdown_radius` is the largest radius of the bearings.
        touchdown_clearance_m: rig
            .spec
            .touchdown
            .iter()
            .map(|t| t.radial_clearance_m)
            .fold(f64::INFINITY, f64::min),
        // The recorded coil current is the control current I_c, which the amplifier stops at
        // its coil limit minus the bias (each coil carries I_b ± I_c within [0, limit]).
        current_limit_a: rig.max_control_current_a(),
        manifest,
        touchdown_bearings,
        summary,
        bless: opts.bless,
    };
    // A golden digest pins the nominal case; a variant's digest differs by design.
    let checks: Vec<(usize, &CheckSpec)> = s
        .checks
        .iter()
        .enumerate()
        .filter(|(_, c)| case.is_nominal() || !matches!(c, CheckSpec::SensorDigest { .. }))
        .collect();
    let specs: Vec<&CheckSpec> = checks.iter().map(|(_, c)| *c).collect();
    result.checks = evaluate(&specs, &ctx, &rig, &files.recording).map_err(anyhow::Error::msg)?;
    if opts.bless {
        bless(case, &checks, result.sensor_digest.as_deref())?;
    }
    Ok(())
}

fn bless(case: &Case, checks: &[(usize, &CheckSpec)], digest: Option<&str>) -> anyhow::Result<()> {
    let Some(digest) = digest else { return Ok(()) };
    for (i, c) in checks {
        if let CheckSpec::SensorDigest { expected } = c {
            if expected != digest {
                crate::bless::bless_digest(&case.scenario.file, *i, digest)?;
            }
        }
    }
    Ok(())
}

/// The default output directory of `rotorhil test`.
pub fn default_out() -> PathBuf {
    Path::new("rotorhil-test").to_owned()
}
