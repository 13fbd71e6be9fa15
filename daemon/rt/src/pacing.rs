//! How the real-time loop waits for its deadlines (`--pacing spin|sleep|auto`), and why.
//!
//! - `sleep` sleeps to a little before each deadline (`clock_nanosleep`, `TIMER_ABSTIME`) and
//!   spins the rest. On a VM each sleep halts the vCPU and each wake is a round trip through
//!   the host (tens of µs), so a 50 µs period is missed a few % of the time.
//! - `spin` never sleeps: it spins on the clock to each absolute deadline, on a CPU of its own.
//!   It costs that CPU entirely, and it only pays where nothing else runs on that CPU: on a CPU
//!   shared with other work, the scheduler hands the CPU to the others in slices of ms.
//! - `auto` spins when the OS has set the loop's CPU aside (`isolcpus`, `nohz_full` or an
//!   isolated cpuset partition lists it), the pin to it succeeded and another CPU is left for
//!   the rest of the process; it sleeps otherwise. Affinity alone does not give a CPU away: other
//!   processes may still be scheduled there, and spinning on a CPU shared with two compilers
//!   missed 13–15 % of deadlines against 3–5 % sleeping (see `tools/bench-pacing.sh`).
//!
//! A spinning thread under SCHED_FIFO never gives the CPU back, so with the kernel's RT
//! throttling on (`kernel.sched_rt_runtime_us` below `sched_rt_period_us`, 950 000 of
//! 1 000 000 by default) the kernel takes the CPU away 50 ms every second: a thousand missed
//! deadlines each time. Spinning therefore runs under SCHED_FIFO only when the throttling is
//! off, and otherwise under SCHED_OTHER at nice −20, with a warning naming the sysctl.

use std::fmt;
use std::str::FromStr;

/// The user's choice of pacing (`--pacing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// Spin when a CPU is set aside for the loop, else sleep.
    #[default]
    Auto,
    /// Spin to every deadline, never sleep.
    Spin,
    /// Sleep to `spin_ns` before every deadline, then spin.
    Sleep,
}

impl Pacing {
    pub fn as_str(self) -> &'static str {
        match self {
            Pacing::Auto => "auto",
            Pacing::Spin => "spin",
            Pacing::Sleep => "sleep",
        }
    }
}

impl fmt::Display for Pacing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Pacing {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Pacing::Auto),
            "spin" => Ok(Pacing::Spin),
            "sleep" => Ok(Pacing::Sleep),
            _ => Err(format!("`{s}`: expected spin, sleep or auto")),
        }
    }
}

/// How the loop waits for a deadline, once decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Spin on the clock to the deadline.
    Spin,
    /// Sleep to `spin_ns` before the deadline, then spin the rest.
    Sleep { spin_ns: u64 },
}

/// The scheduling the loop's thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheduling {
    /// SCHED_FIFO at this priority.
    Fifo(u8),
    /// SCHED_OTHER at nice −20 (the most CFS gives; never throttled).
    OtherNice20,
    /// Leave the thread as it is (SCHED_OTHER as started).
    Unchanged,
}

/// The kernel's RT throttling: `kernel.sched_rt_runtime_us` of `kernel.sched_rt_period_us`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtThrottle {
    /// −1 turns the throttling off.
    pub runtime_us: i64,
    pub period_us: i64,
}

impl RtThrottle {
    /// The kernel's default, assumed when the sysctls cannot be read.
    pub const DEFAULT: RtThrottle = RtThrottle {
        runtime_us: 950_000,
        period_us: 1_000_000,
    };

    /// Whether an RT thread that never sleeps loses the CPU for a while every period.
    pub fn throttles(self) -> bool {
        self.runtime_us >= 0 && self.runtime_us < self.period_us
    }

    /// Reads the two sysctls (None if either is missing or unreadable).
    pub fn read() -> Option<RtThrottle> {
        let read = |name: &str| -> Option<i64> {
            std::fs::read_to_string(format!("/proc/sys/kernel/{name}"))
                .ok()?
                .trim()
                .parse()
                .ok()
        };
        Some(RtThrottle {
            runtime_us: read("sched_rt_runtime_us")?,
            period_us: read("sched_rt_period_us")?,
        })
    }
}

/// What the decision looks at, gathered by [`PacingFacts::probe`] (or made up in tests).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PacingFacts {
    /// The loop's CPU (`--cpu`).
    pub cpu: usize,
    /// The pin to `cpu` succeeded.
    pub pinned: bool,
    /// CPUs other than `cpu` in the process's affinity mask before the pin: where the rest of
    /// the process (and the system) can run.
    pub other_cpus: usize,
    /// The OS lists `cpu` as set aside (isolcpus, nohz_full or an isolated cpuset partition).
    pub cpu_isolated: bool,
    /// The RT throttling, if it could be read.
    pub rt_throttle: Option<RtThrottle>,
}

/// The decision: how to wait, under which scheduling, why, and what the user should know.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PacingPlan {
    pub wait: Wait,
    pub scheduling: Scheduling,
    /// One line for the user: what was chosen and why.
    pub reason: String,
    pub warnings: Vec<String>,
}

impl PacingPlan {
    /// `spin` or `sleep`, as the summary names the pacing that ran.
    pub fn name(&self) -> &'static str {
        match self.wait {
            Wait::Spin => "spin",
            Wait::Sleep { .. } => "sleep",
        }
    }
}

/// Decides the pacing from the user's `choice`, the FIFO priority wished for (`None`: stay
/// SCHED_OTHER) and the sleep pacing's spin, given `facts`. Pure, so it is tested with made-up
/// facts; see the module documentation for the rules and the measurements behind them.
pub fn decide(
    choice: Pacing,
    fifo_priority: Option<u8>,
    spin_ns: u64,
    period_ns: u64,
    facts: &PacingFacts,
) -> PacingPlan {
    let cpu = facts.cpu;
    let mut warnings = Vec::new();
    let (spin, why) = match choice {
        Pacing::Spin => (true, "--pacing spin".to_owned()),
        Pacing::Sleep => (false, "--pacing sleep".to_owned()),
        Pacing::Auto if !facts.pinned => (
            false,
            format!("auto: the loop could not be pinned to CPU {cpu}"),
        ),
        Pacing::Auto if facts.other_cpus == 0 => (
            false,
            format!("auto: CPU {cpu} is the process's only CPU, spinning would starve the rest"),
        ),
        Pacing::Auto if !facts.cpu_isolated => (
            false,
            format!(
                "auto: CPU {cpu} is not set aside (isolcpus, nohz_full or an isolated cpuset), \
                 other tasks may run there; use --pacing spin if it is free"
            ),
        ),
        Pacing::Auto => (
            true,
            format!("auto: CPU {cpu} is set aside for the loop and the pin succeeded"),
        ),
    };
    if spin && !facts.pinned {
        warnings.push(format!(
            "--pacing spin without the pin to CPU {cpu}: the spinning loop competes with \
             everything else for the CPUs"
        ));
    }
    if spin && facts.pinned && !facts.cpu_isolated {
        warnings.push(format!(
            "--pacing spin on CPU {cpu}, which the OS has not set aside (isolcpus, nohz_full or \
             an isolated cpuset): tasks scheduled there take it from the spinning loop for ms \
             at a time; on a shared CPU --pacing sleep misses fewer deadlines"
        ));
    }
    let throttle = facts.rt_throttle.unwrap_or(RtThrottle::DEFAULT);
    let scheduling = match fifo_priority {
        Some(p) if spin && throttle.throttles() => {
            warnings.push(format!(
                "spin pacing: SCHED_FIFO would be throttled by the kernel \
                 (kernel.sched_rt_runtime_us = {} of kernel.sched_rt_period_us = {}{}: a \
                 spinning RT thread loses its CPU for {} ms every {} ms), so the loop spins \
                 under SCHED_OTHER at nice -20 instead of SCHED_FIFO priority {p}; \
                 `sysctl kernel.sched_rt_runtime_us=-1` lets it spin under SCHED_FIFO",
                throttle.runtime_us,
                throttle.period_us,
                if facts.rt_throttle.is_none() {
                    ", assumed: unreadable"
                } else {
                    ""
                },
                (throttle.period_us - throttle.runtime_us) / 1000,
                throttle.period_us / 1000,
            ));
            Scheduling::OtherNice20
        }
        Some(p) => {
            if !spin && spin_ns >= period_ns && throttle.throttles() {
                warnings.push(format!(
                    "--spin-us {} is not below the period ({} µs): the loop never sleeps, and \
                     SCHED_FIFO is throttled by kernel.sched_rt_runtime_us = {} (the CPU taken \
                     away {} ms every {} ms); use --pacing spin",
                    spin_ns / 1000,
                    period_ns / 1000,
                    throttle.runtime_us,
                    (throttle.period_us - throttle.runtime_us) / 1000,
                    throttle.period_us / 1000,
                ));
            }
            Scheduling::Fifo(p)
        }
        None if spin => Scheduling::OtherNice20,
        None => Scheduling::Unchanged,
    };
    let wait = if spin {
        Wait::Spin
    } else {
        Wait::Sleep { spin_ns }
    };
    let how = match wait {
        Wait::Spin => "spin to every deadline".to_owned(),
        Wait::Sleep { spin_ns } => format!("sleep, then spin the last {} µs", spin_ns / 1000),
    };
    let sched = match scheduling {
        Scheduling::Fifo(p) => format!("SCHED_FIFO {p}"),
        Scheduling::OtherNice20 => "SCHED_OTHER nice -20".to_owned(),
        Scheduling::Unchanged => "SCHED_OTHER".to_owned(),
    };
    PacingPlan {
        wait,
        scheduling,
        reason: format!("{how}, {sched} ({why})"),
        warnings,
    }
}

/// CPUs of a kernel CPU list such as `0-3,8,10-11` (empty text: none).
pub fn parse_cpu_list(text: &str) -> Result<Vec<usize>, String> {
    let mut cpus = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.is_empty()) {
        let num = |t: &str| -> Result<usize, String> {
            t.parse::<usize>()
                .ok()
                .filter(|&n| n < 1024)
                .ok_or_else(|| {
                    format!("`{t}` in CPU list `{}` is not a CPU 0 to 1023", text.trim())
                })
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(format!(
                        "`{part}` in CPU list `{}` runs backwards",
                        text.trim()
                    ));
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(num(part)?),
        }
    }
    Ok(cpus)
}

/// The files where Linux lists the CPUs it keeps general work off.
const ISOLATION_LISTS: [&str; 3] = [
    "/sys/devices/system/cpu/isolated",
    "/sys/devices/system/cpu/nohz_full",
    "/sys/fs/cgroup/cpuset.cpus.isolated",
];

impl PacingFacts {
    /// Reads what [`decide`] needs about `cpu` from the OS; `pinned` and `other_cpus` come
    /// from the caller, which pins.
    pub fn probe(cpu: usize, pinned: bool, other_cpus: usize) -> PacingFacts {
        let cpu_isolated = ISOLATION_LISTS.iter().any(|path| {
            std::fs::read_to_string(path)
                .ok()
                .and_then(|t| parse_cpu_list(&t).ok())
                .is_some_and(|cpus| cpus.contains(&cpu))
        });
        PacingFacts {
            cpu,
            pinned,
            other_cpus,
            cpu_isolated,
            rt_throttle: RtThrottle::read(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: u64 = 50_000;

    fn facts() -> PacingFacts {
        PacingFacts {
            cpu: 1,
            pinned: true,
            other_cpus: 1,
            cpu_isolated: true,
            rt_throttle: Some(RtThrottle::DEFAULT),
        }
    }

    fn unthrottled() -> Option<RtThrottle> {
        Some(RtThrottle {
            runtime_us: -1,
            period_us: 1_000_000,
        })
    }

    #[test]
    fn pacing_parses_its_three_names_and_refuses_others_by_name() {
        for p in [Pacing::Auto, Pacing::Spin, Pacing::Sleep] {
            assert_eq!(p.as_str().parse::<Pacing>(), Ok(p));
            assert_eq!(p.to_string(), p.as_str());
        }
        assert_eq!(Pacing::default(), Pacing::Auto);
        for bad in ["", "Spin", "busy", "sleep "] {
            let e = bad.parse::<Pacing>().expect_err(bad);
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains("spin, sleep or auto"),
                "{e}"
            );
        }
    }

    #[test]
    fn auto_spins_only_on_a_pinned_isolated_cpu_with_another_cpu_left() {
        let spin = |f: &PacingFacts| decide(Pacing::Auto, Some(80), 5_000, PERIOD, f).wait;
        assert_eq!(spin(&facts()), Wait::Spin);
        let sleep = Wait::Sleep { spin_ns: 5_000 };
        let not_pinned = PacingFacts {
            pinned: false,
            ..facts()
        };
        assert_eq!(spin(&not_pinned), sleep);
        let alone = PacingFacts {
            other_cpus: 0,
            ..facts()
        };
        assert_eq!(spin(&alone), sleep);
        let shared = PacingFacts {
            cpu_isolated: false,
            ..facts()
        };
        assert_eq!(spin(&shared), sleep);
        let plan = decide(Pacing::Auto, Some(80), 5_000, PERIOD, &shared);
        assert!(
            plan.reason.contains("CPU 1 is not set aside"),
            "{}",
            plan.reason
        );
        assert!(
            plan.reason.starts_with("sleep, then spin the last 5 µs"),
            "{}",
            plan.reason
        );
        assert_eq!(plan.scheduling, Scheduling::Fifo(80));
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
    }

    #[test]
    fn explicit_choices_win_over_the_facts() {
        let nothing = PacingFacts {
            pinned: false,
            other_cpus: 0,
            cpu_isolated: false,
            ..facts()
        };
        let plan = decide(Pacing::Spin, None, 5_000, PERIOD, &nothing);
        assert_eq!(plan.wait, Wait::Spin);
        assert!(
            plan.warnings[0].contains("without the pin to CPU 1"),
            "{:?}",
            plan.warnings
        );
        let shared = PacingFacts {
            cpu_isolated: false,
            rt_throttle: unthrottled(),
            ..facts()
        };
        let plan = decide(Pacing::Spin, Some(80), 5_000, PERIOD, &shared);
        assert_eq!(plan.wait, Wait::Spin);
        assert_eq!(plan.scheduling, Scheduling::Fifo(80));
        assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
        assert!(
            plan.warnings[0].contains("CPU 1, which the OS has not set aside"),
            "{:?}",
            plan.warnings
        );
        let plan = decide(Pacing::Sleep, Some(80), 7_000, PERIOD, &facts());
        assert_eq!(plan.wait, Wait::Sleep { spin_ns: 7_000 });
        assert_eq!(plan.scheduling, Scheduling::Fifo(80));
        assert_eq!(plan.name(), "sleep");
    }

    #[test]
    fn spinning_under_fifo_needs_the_rt_throttling_off() {
        // Throttled (the default, or unreadable): SCHED_OTHER nice -20 and a warning naming
        // the sysctl and the 50 ms the kernel would take every second.
        for throttle in [Some(RtThrottle::DEFAULT), None] {
            let f = PacingFacts {
                rt_throttle: throttle,
                ..facts()
            };
            let plan = decide(Pacing::Spin, Some(80), 5_000, PERIOD, &f);
            assert_eq!(plan.scheduling, Scheduling::OtherNice20);
            let w = plan.warnings.join("\n");
            assert!(w.contains("kernel.sched_rt_runtime_us = 950000"), "{w}");
            assert!(w.contains("50 ms every 1000 ms"), "{w}");
            assert!(w.contains("sysctl kernel.sched_rt_runtime_us=-1"), "{w}");
            assert_eq!(w.contains("unreadable"), throttle.is_none(), "{w}");
        }
        let free = PacingFacts {
            rt_throttle: unthrottled(),
            ..facts()
        };
        let plan = decide(Pacing::Spin, Some(80), 5_000, PERIOD, &free);
        assert_eq!(plan.scheduling, Scheduling::Fifo(80));
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
        assert_eq!(
            plan.reason,
            "spin to every deadline, SCHED_FIFO 80 (--pacing spin)"
        );
        // Runtime equal to the period is no throttling either.
        let full = RtThrottle {
            runtime_us: 1_000_000,
            period_us: 1_000_000,
        };
        assert!(!full.throttles());
        assert!(RtThrottle::DEFAULT.throttles());
        // No FIFO wished: spinning still asks for nice -20, sleeping leaves the thread be.
        let plan = decide(Pacing::Spin, None, 5_000, PERIOD, &free);
        assert_eq!(plan.scheduling, Scheduling::OtherNice20);
        let plan = decide(Pacing::Sleep, None, 5_000, PERIOD, &free);
        assert_eq!(plan.scheduling, Scheduling::Unchanged);
    }

    #[test]
    fn a_sleep_pacing_that_never_sleeps_is_warned_about_under_throttling() {
        let plan = decide(Pacing::Sleep, Some(80), 60_000, PERIOD, &facts());
        assert_eq!(plan.scheduling, Scheduling::Fifo(80));
        assert!(
            plan.warnings[0].contains("--spin-us 60"),
            "{:?}",
            plan.warnings
        );
        let free = PacingFacts {
            rt_throttle: unthrottled(),
            ..facts()
        };
        assert!(decide(Pacing::Sleep, Some(80), 60_000, PERIOD, &free)
            .warnings
            .is_empty());
        assert!(decide(Pacing::Sleep, Some(80), 49_000, PERIOD, &facts())
            .warnings
            .is_empty());
    }

    #[test]
    fn cpu_lists_parse_like_the_kernel_writes_them() {
        assert_eq!(parse_cpu_list(""), Ok(vec![]));
        assert_eq!(parse_cpu_list("\n"), Ok(vec![]));
        assert_eq!(parse_cpu_list("1\n"), Ok(vec![1]));
        assert_eq!(parse_cpu_list("0-2,5,7-8"), Ok(vec![0, 1, 2, 5, 7, 8]));
        for bad in ["x", "3-1", "1-", "-1", "1,,2a", "5000"] {
            let e = parse_cpu_list(bad).expect_err(bad);
            assert!(e.contains("CPU list"), "{bad}: {e}");
        }
    }
}
