//! Setting up the thread that runs the real-time loop: timer slack, locked memory, the pin to
//! its CPU, the other threads of the process moved off that CPU, and the scheduling the
//! pacing needs. Each step is tried and, where the OS refuses it, reported as a warning; the
//! run goes on.

use nix::sched::{sched_getaffinity, sched_setaffinity, CpuSet};
use nix::unistd::Pid;

use crate::pacing::{decide, Pacing, PacingFacts, PacingPlan, Scheduling};
use crate::realtime::{RealtimeOptions, SetupReport};

/// What [`setup_paced_thread`] did: the plan (how to wait, why) and the warnings.
#[derive(Debug, Clone, PartialEq)]
pub struct PacedSetup {
    pub plan: PacingPlan,
    /// Other threads of the process moved off the loop's CPU.
    pub threads_moved: usize,
    pub warnings: Vec<String>,
}

fn set_timer_slack(warnings: &mut Vec<String>) {
    if let Err(e) = nix::sys::prctl::set_timerslack(1) {
        warnings.push(format!(
            "cannot set timer slack to 1 ns ({e}); sleeps may wake up to 50 µs late"
        ));
    }
}

fn lock_memory(warnings: &mut Vec<String>) {
    use nix::sys::mman::{mlockall, MlockAllFlags};
    if let Err(e) = mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
        warnings.push(format!(
            "cannot lock memory ({e}); page faults may delay steps"
        ));
    }
}

fn set_scheduling(
    policy: thread_priority::ThreadSchedulePolicy,
    priority: thread_priority::ThreadPriority,
) -> Result<(), String> {
    thread_priority::set_thread_priority_and_policy(
        thread_priority::thread_native_id(),
        priority,
        policy,
    )
    .map_err(|e| format!("{e:?}"))
}

fn set_fifo(p: u8, warnings: &mut Vec<String>) {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let result = ThreadPriorityValue::try_from(p.min(99))
        .map_err(|e| format!("{e:?}"))
        .and_then(|v| {
            set_scheduling(
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
                ThreadPriority::Crossplatform(v),
            )
        });
    if let Err(e) = result {
        warnings.push(format!(
            "cannot switch to SCHED_FIFO priority {p} ({e}); running SCHED_OTHER"
        ));
    }
}

fn set_nice_20(warnings: &mut Vec<String>) {
    use thread_priority::{NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy};
    // `Max` under a normal policy is nice -20 (thread-priority sets it with setpriority, which
    // Linux applies to the calling thread).
    if let Err(e) = set_scheduling(
        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
        ThreadPriority::Max,
    ) {
        warnings.push(format!(
            "cannot raise the loop to nice -20 ({e}); other tasks on its CPU share it evenly"
        ));
    }
}

fn pin(cpu: usize, warnings: &mut Vec<String>) -> bool {
    let ok = core_affinity::set_for_current(core_affinity::CoreId { id: cpu });
    if !ok {
        warnings.push(format!(
            "cannot pin to CPU {cpu}; the scheduler may move the loop"
        ));
    }
    ok
}

/// Applies what it can of the RT set-up to the calling thread (timer slack, locked memory,
/// SCHED_FIFO, the pin), as it always did; the daemon's loop uses [`setup_paced_thread`].
pub fn setup_current_thread(options: &RealtimeOptions) -> SetupReport {
    let mut report = SetupReport::default();
    set_timer_slack(&mut report.warnings);
    if options.lock_memory {
        lock_memory(&mut report.warnings);
    }
    if let Some(p) = options.fifo_priority {
        set_fifo(p, &mut report.warnings);
    }
    if let Some(cpu) = options.cpu {
        pin(cpu, &mut report.warnings);
    }
    report
}

/// CPUs set in the calling thread's affinity mask.
fn own_cpus() -> Vec<usize> {
    match sched_getaffinity(Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count())
            .filter(|&c| set.is_set(c).unwrap_or(false))
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// Moves every other thread of this process off `cpu`, onto `rest` where its own mask would
/// be empty. Returns how many threads were moved; a thread that ended meanwhile is skipped.
/// Threads the loop's thread starts later inherit its one-CPU mask, so the daemon starts its
/// helper threads (status, control API, histogram writer, recorder, logger) before this.
pub fn move_other_threads_off(cpu: usize, rest: &[usize]) -> Result<usize, String> {
    let me = nix::unistd::gettid();
    let tasks = std::fs::read_dir("/proc/self/task")
        .map_err(|e| format!("cannot list /proc/self/task ({e})"))?;
    let mut moved = 0;
    let mut failed = Vec::new();
    for entry in tasks.flatten() {
        let Some(tid) = entry
            .file_name()
            .to_str()
            .and_then(|t| t.parse::<i32>().ok())
        else {
            continue;
        };
        let tid = Pid::from_raw(tid);
        if tid == me {
            continue;
        }
        let Ok(mut set) = sched_getaffinity(tid) else {
            continue; // ended meanwhile
        };
        if !set.is_set(cpu).unwrap_or(false) {
            continue;
        }
        let _ = set.unset(cpu);
        if (0..CpuSet::count()).all(|c| !set.is_set(c).unwrap_or(false)) {
            for &c in rest {
                let _ = set.set(c);
            }
        }
        match sched_setaffinity(tid, &set) {
            Ok(()) => moved += 1,
            Err(nix::errno::Errno::ESRCH) => {}
            Err(e) => failed.push(format!("thread {tid}: {e}")),
        }
    }
    if failed.is_empty() {
        Ok(moved)
    } else {
        Err(failed.join(", "))
    }
}

/// Sets up the calling thread for the loop with `pacing`: timer slack, locked memory, the pin
/// to `options.cpu`, the process's other threads moved off that CPU, then the scheduling that
/// [`decide`] picks for the pacing (SCHED_FIFO, or nice -20 for a throttled spin).
pub fn setup_paced_thread(options: &RealtimeOptions, pacing: Pacing) -> PacedSetup {
    let mut warnings = Vec::new();
    set_timer_slack(&mut warnings);
    if options.lock_memory {
        lock_memory(&mut warnings);
    }
    let before = own_cpus();
    let (cpu, pinned) = match options.cpu {
        Some(cpu) => (cpu, pin(cpu, &mut warnings)),
        None => (0, false),
    };
    let rest: Vec<usize> = before.iter().copied().filter(|&c| c != cpu).collect();
    let mut threads_moved = 0;
    if pinned && !rest.is_empty() {
        match move_other_threads_off(cpu, &rest) {
            Ok(n) => threads_moved = n,
            Err(e) => warnings.push(format!(
                "cannot move the daemon's other threads off CPU {cpu} ({e}); they may delay the loop"
            )),
        }
    }
    let facts = PacingFacts::probe(cpu, pinned, rest.len());
    let plan = decide(
        pacing,
        options.fifo_priority,
        options.spin_ns,
        options.period_ns,
        &facts,
    );
    warnings.extend(plan.warnings.iter().cloned());
    match plan.scheduling {
        Scheduling::Fifo(p) => set_fifo(p, &mut warnings),
        Scheduling::OtherNice20 => set_nice_20(&mut warnings),
        Scheduling::Unchanged => {}
    }
    PacedSetup {
        plan,
        threads_moved,
        warnings,
    }
}
