//! How one end of a link waits for the other's next frame: the one wait-mode type and the one
//! parser of its spec (`block`, `spin`, `hybrid`, `hybrid:<N>us`), shared by the daemon
//! (`rotorhild --wait`), `rotorhil-ctrl --wait`, the C client (`rotorhil_wait_parse`) and,
//! mirrored and checked against this one by a test, the Python client.
//!
//! In lockstep the two ends take turns: while the daemon steps the plant the controller waits
//! for the next sensor frame, and while the controller computes the daemon waits for its
//! answer. Each wait is a few µs when the other side is running, so how it waits sets the speed:
//! a blocking wait costs a wake-up by the kernel (a context switch on one CPU, the wake of a
//! halted vCPU on two: 10–80 µs on a VM) on every step, a spinning one costs a core.
//! [`WaitMode::Hybrid`] spins for a bounded time and then blocks: it runs at the spinning speed
//! while the other side answers within the budget, and gives the CPU back when it does not (a
//! controller paused in a debugger, a process descheduled, one CPU for both).

use core::fmt;

/// How an end waits for the other side's next frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Block on the event (the iceoryx2 listener, `poll(2)` on a CAN socket) at once: no CPU
    /// while waiting, a kernel wake-up on every frame.
    Block,
    /// Poll the receive and never block: the lowest latency, a busy core for the whole wait.
    Spin,
    /// Poll for up to `spin_ns` of a wait, then block for the rest of it.
    Hybrid { spin_ns: u64 },
}

impl WaitMode {
    /// The spin budget of `hybrid` without a number (ns). A lockstep wait for a live peer is
    /// its compute time plus a transport hop: 1–3 µs for `rotorhil-ctrl` and the C firmware,
    /// ~20–40 µs per step for the Python controller (see `docs/protocol.md`). 200 µs covers
    /// these with a margin, yet is well below a scheduler time slice (~3 ms), so a peer that
    /// has lost its CPU costs at most 0.2 ms of spinning before this end blocks and lets it run.
    pub const DEFAULT_SPIN_NS: u64 = 200_000;

    /// The largest spin budget `hybrid:<N>us` takes (1 s): longer, and a hybrid wait is a spin.
    pub const MAX_SPIN_US: u64 = 1_000_000;

    /// The default of every end in lockstep: `hybrid` with [`Self::DEFAULT_SPIN_NS`].
    pub const DEFAULT: WaitMode = WaitMode::Hybrid {
        spin_ns: Self::DEFAULT_SPIN_NS,
    };

    /// The spec of the modes this parser takes, for help texts and errors.
    pub const SYNTAX: &'static str = "block, spin, hybrid or hybrid:<N>us";

    /// Parses a wait spec: `block`, `spin`, `hybrid` (the default budget) or `hybrid:<N>us`
    /// (N whole µs, from 1 to [`Self::MAX_SPIN_US`]). Case and surrounding blanks matter not;
    /// anything else is an error that names the spec.
    pub fn parse(spec: &str) -> Result<WaitMode, WaitSpecError<'_>> {
        let err = |problem| WaitSpecError { spec, problem };
        let s = spec.trim();
        if s.eq_ignore_ascii_case("block") {
            return Ok(WaitMode::Block);
        }
        if s.eq_ignore_ascii_case("spin") {
            return Ok(WaitMode::Spin);
        }
        if s.eq_ignore_ascii_case("hybrid") {
            return Ok(WaitMode::DEFAULT);
        }
        let Some(budget) = strip_prefix_ignore_case(s, "hybrid:") else {
            return Err(err(WaitSpecProblem::UnknownMode));
        };
        let budget = budget.trim();
        let Some(number) = strip_suffix_ignore_case(budget, "us")
            .or_else(|| budget.strip_suffix("µs"))
            .map(str::trim)
        else {
            return Err(err(WaitSpecProblem::NotMicroseconds));
        };
        let us: u64 = number
            .parse()
            .map_err(|_| err(WaitSpecProblem::NotANumber))?;
        if !(1..=Self::MAX_SPIN_US).contains(&us) {
            return Err(err(WaitSpecProblem::OutOfRange));
        }
        Ok(WaitMode::Hybrid {
            spin_ns: us * 1_000,
        })
    }

    /// What a wait that has gone on for `waited_ns` does before it polls again: the decision
    /// of every wait loop, so the transitions are tested here once. `spin` always spins;
    /// `block` always blocks; `hybrid` spins for [`YIELD_AFTER_NS`], then polls yielding the
    /// CPU between polls until its budget is spent, then blocks.
    pub fn phase_at(self, waited_ns: u64) -> WaitPhase {
        match self {
            WaitMode::Block => WaitPhase::Block,
            WaitMode::Spin => WaitPhase::Spin,
            WaitMode::Hybrid { spin_ns } if waited_ns >= spin_ns => WaitPhase::Block,
            WaitMode::Hybrid { .. } if waited_ns < YIELD_AFTER_NS => WaitPhase::Spin,
            WaitMode::Hybrid { .. } => WaitPhase::Yield,
        }
    }

    /// The mode a controller waits by for its next frame: this one after a lockstep frame
    /// (the daemon waits for the answer, so the next frame follows within microseconds);
    /// after a real-time frame, or before the first, `hybrid` blocks at once. Real-time frames
    /// come one per step period (50 µs), so a spin budget longer than that would spin all the
    /// time and take a core from the daemon; choose `spin` for that. `block` and `spin` are
    /// kept as they are.
    pub fn between(self, after_lockstep_frame: bool) -> WaitMode {
        match self {
            WaitMode::Hybrid { .. } if !after_lockstep_frame => WaitMode::Block,
            other => other,
        }
    }

    /// Whether a wait that has gone on for `waited_ns` still polls without blocking.
    pub fn spins_at(self, waited_ns: u64) -> bool {
        self.phase_at(waited_ns) != WaitPhase::Block
    }

    /// The spin budget (ns): 0 for `block`, `u64::MAX` for `spin`.
    pub fn spin_ns(self) -> u64 {
        match self {
            WaitMode::Block => 0,
            WaitMode::Spin => u64::MAX,
            WaitMode::Hybrid { spin_ns } => spin_ns,
        }
    }
}

/// How long a hybrid wait spins flat out before it yields between polls (ns). A live peer on
/// its own CPU answers within it (a `rotorhil-ctrl` round trip is 2–5 µs at p99), so the fast
/// path never makes a system call. A peer that shares this end's CPU cannot answer while this
/// end spins: from here on each poll yields (`sched_yield`), so it runs at once and a step costs
/// about a context switch instead of a whole spin budget.
pub const YIELD_AFTER_NS: u64 = 5_000;

/// What a wait does before its next poll (see [`WaitMode::phase_at`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitPhase {
    /// Poll again at once (a spin-loop hint between polls).
    Spin,
    /// Yield the CPU (`sched_yield`), then poll again.
    Yield,
    /// Block on the event until the other side notifies (or a short timeout).
    Block,
}

impl Default for WaitMode {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The spec the parser takes back: `block`, `spin`, `hybrid:<N>us`.
impl fmt::Display for WaitMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitMode::Block => f.write_str("block"),
            WaitMode::Spin => f.write_str("spin"),
            // Budgets below 1 µs come only from code (the C API): shown in ns there.
            WaitMode::Hybrid { spin_ns } if spin_ns % 1_000 != 0 => {
                write!(f, "hybrid ({spin_ns} ns)")
            }
            WaitMode::Hybrid { spin_ns } => write!(f, "hybrid:{}us", spin_ns / 1_000),
        }
    }
}

/// What is wrong with a wait spec.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitSpecProblem {
    /// Not `block`, `spin`, `hybrid` or `hybrid:…`.
    UnknownMode,
    /// The budget has no `us` unit.
    NotMicroseconds,
    /// The budget is not a whole number.
    NotANumber,
    /// The budget is 0 or above [`WaitMode::MAX_SPIN_US`].
    OutOfRange,
}

/// A wait spec the parser refused, with the spec itself (so the message names it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WaitSpecError<'a> {
    pub spec: &'a str,
    pub problem: WaitSpecProblem,
}

impl fmt::Display for WaitSpecError<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "wait mode {:?}: ", self.spec)?;
        match self.problem {
            WaitSpecProblem::UnknownMode => write!(f, "expected {}", WaitMode::SYNTAX),
            WaitSpecProblem::NotMicroseconds => {
                f.write_str("the spin budget is in µs, e.g. hybrid:200us")
            }
            WaitSpecProblem::NotANumber => {
                f.write_str("the spin budget is a whole number of µs, e.g. hybrid:200us")
            }
            WaitSpecProblem::OutOfRange => write!(
                f,
                "the spin budget is from 1 to {} µs (0 is `block`)",
                WaitMode::MAX_SPIN_US
            ),
        }
    }
}

fn strip_prefix_ignore_case<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let head = s.get(..prefix.len())?;
    head.eq_ignore_ascii_case(prefix)
        .then(|| &s[prefix.len()..])
}

fn strip_suffix_ignore_case<'a>(s: &'a str, suffix: &str) -> Option<&'a str> {
    let cut = s.len().checked_sub(suffix.len())?;
    let tail = s.get(cut..)?;
    tail.eq_ignore_ascii_case(suffix).then(|| &s[..cut])
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::string::ToString;

    #[test]
    fn every_mode_parses_and_prints_back() {
        let cases = [
            ("block", WaitMode::Block),
            ("spin", WaitMode::Spin),
            ("hybrid", WaitMode::DEFAULT),
            (" Hybrid ", WaitMode::DEFAULT),
            ("SPIN", WaitMode::Spin),
            ("hybrid:50us", WaitMode::Hybrid { spin_ns: 50_000 }),
            ("hybrid: 7 us", WaitMode::Hybrid { spin_ns: 7_000 }),
            ("hybrid:1µs", WaitMode::Hybrid { spin_ns: 1_000 }),
            (
                "hybrid:1000000US",
                WaitMode::Hybrid {
                    spin_ns: 1_000_000_000,
                },
            ),
        ];
        for (spec, mode) in cases {
            assert_eq!(WaitMode::parse(spec), Ok(mode), "{spec}");
            let shown = mode.to_string();
            assert_eq!(WaitMode::parse(&shown), Ok(mode), "{spec} → {shown}");
        }
        assert_eq!(WaitMode::default().to_string(), "hybrid:200us");
    }

    #[test]
    fn every_bad_spec_is_an_error_that_names_it() {
        let cases = [
            ("", WaitSpecProblem::UnknownMode),
            ("busy", WaitSpecProblem::UnknownMode),
            ("blocking", WaitSpecProblem::UnknownMode),
            ("hybrid50us", WaitSpecProblem::UnknownMode),
            ("spin:5us", WaitSpecProblem::UnknownMode),
            ("hybrid:", WaitSpecProblem::NotMicroseconds),
            ("hybrid:50", WaitSpecProblem::NotMicroseconds),
            ("hybrid:5ms", WaitSpecProblem::NotMicroseconds),
            ("hybrid:us", WaitSpecProblem::NotANumber),
            ("hybrid:-5us", WaitSpecProblem::NotANumber),
            ("hybrid:2.5us", WaitSpecProblem::NotANumber),
            ("hybrid:99999999999999999999us", WaitSpecProblem::NotANumber),
            ("hybrid:0us", WaitSpecProblem::OutOfRange),
            ("hybrid:1000001us", WaitSpecProblem::OutOfRange),
        ];
        for (spec, problem) in cases {
            let e = WaitMode::parse(spec).expect_err(spec);
            assert_eq!(e.problem, problem, "{spec}");
            let text = e.to_string();
            assert!(
                text.starts_with(&std::format!("wait mode {spec:?}: ")),
                "{text}"
            );
        }
        // A multi-byte character where the prefix would end must not split it.
        assert!(WaitMode::parse("hybri€:5us").is_err());
    }

    #[test]
    fn a_controller_spins_hybrid_only_between_lockstep_frames() {
        let h = WaitMode::Hybrid { spin_ns: 9_000 };
        assert_eq!(h.between(true), h);
        assert_eq!(h.between(false), WaitMode::Block);
        for m in [WaitMode::Spin, WaitMode::Block] {
            assert_eq!((m.between(true), m.between(false)), (m, m));
        }
    }

    #[test]
    fn a_hybrid_wait_spins_then_yields_until_its_budget_then_blocks() {
        let h = WaitMode::Hybrid { spin_ns: 50_000 };
        assert_eq!(h.phase_at(0), WaitPhase::Spin);
        assert_eq!(h.phase_at(YIELD_AFTER_NS - 1), WaitPhase::Spin);
        assert_eq!(h.phase_at(YIELD_AFTER_NS), WaitPhase::Yield);
        assert_eq!(h.phase_at(49_999), WaitPhase::Yield);
        assert_eq!(h.phase_at(50_000), WaitPhase::Block, "the budget spent");
        assert_eq!(h.phase_at(u64::MAX), WaitPhase::Block);
        // A budget below the flat-out spin never yields.
        let short = WaitMode::Hybrid { spin_ns: 1_000 };
        assert_eq!(short.phase_at(999), WaitPhase::Spin);
        assert_eq!(short.phase_at(1_000), WaitPhase::Block);
        assert_eq!(WaitMode::Spin.phase_at(u64::MAX), WaitPhase::Spin);
        assert_eq!(WaitMode::Block.phase_at(0), WaitPhase::Block);
        let h = short;
        assert!(h.spins_at(0));
        assert!(h.spins_at(999));
        assert!(!h.spins_at(1_000), "the budget spent: block");
        assert!(!h.spins_at(u64::MAX));
        assert!(WaitMode::Spin.spins_at(u64::MAX), "spin never blocks");
        assert!(!WaitMode::Block.spins_at(0), "block never spins");
        assert_eq!(
            (
                WaitMode::Block.spin_ns(),
                h.spin_ns(),
                WaitMode::Spin.spin_ns()
            ),
            (0, 1_000, u64::MAX)
        );
    }
}
