//! Instruction counts of the lockstep tick and the plant step, robust to machine load (the
//! criterion figures of `benches/lockstep.rs` are not, on a shared machine). Runs a fixed
//! number of each operation inside its own never-inlined function, so a callgrind run that
//! collects only those functions gives instructions per operation:
//!
//! ```text
//! cargo bench -p rotorhil-rt --bench tick_instructions --no-run
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/tick.cg \
//!   --toggle-collect='tick_instructions::measure_*' target/release/deps/tick_instructions-*
//! callgrind_annotate --inclusive=yes /tmp/tick.cg | grep 'measure_.*\['
//! ```
//!
//! Each `measure_*` runs 10 000 operations: the tick (its loop also records each tick's
//! command, a few instructions), the plant's sense + step replaying those commands, a bare
//! nalgebra `gemv` and a bare `discrete::mat_vec` of the state size, and `DiscretePlant`'s
//! step + output (the plant's `benches/step.rs`).
//!
//! Without valgrind it prints the wall time per operation (noisy under load).

use std::hint::black_box;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::discrete::{mat_vec, DiscretePlant, PlantState as LinearState};
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::{Command, Plant, PlantState};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::lockstep::{InternalController, LockstepOptions, Stepper};

/// Operations counted per measurement (instructions per operation = total / this).
const COUNT: u64 = 10_000;

#[inline(never)]
fn measure_ticks(
    stepper: &mut Stepper,
    state: &mut PlantState,
    source: &mut InternalController,
    commands: &mut Vec<Command>,
) {
    for _ in 0..COUNT {
        black_box(stepper.tick(state, source, &mut |_, _| {}));
        commands.push(with_injection_of(stepper));
    }
}

/// The command the plant got at the last tick.
fn with_injection_of(stepper: &Stepper) -> Command {
    let (c, i) = stepper.last_command();
    rotorhil_rt::lockstep::with_injection(c, i)
}

#[inline(never)]
fn measure_plant_sense_step(plant: &Plant, state: &mut PlantState, commands: &[Command]) {
    for c in commands {
        black_box(plant.sense(state));
        plant.step(state, black_box(c));
    }
}

#[inline(never)]
fn measure_discrete_step(plant: &DiscretePlant, state: &mut LinearState, u: &DVector<f64>) {
    let mut y = DVector::zeros(plant.c.nrows());
    for _ in 0..COUNT {
        plant.step(state, black_box(u));
        plant.output(state, &mut y);
        black_box(&y);
    }
}

#[inline(never)]
fn measure_kernel(a: &DMatrix<f64>, x: &DVector<f64>, out: &mut DVector<f64>) {
    for _ in 0..COUNT {
        mat_vec(out.as_mut_slice(), a, black_box(x.as_slice()), None);
        black_box(&out);
    }
}

#[inline(never)]
fn measure_matvec(a: &DMatrix<f64>, x: &DVector<f64>, out: &mut DVector<f64>) {
    for _ in 0..COUNT {
        out.gemv(1.0, a, black_box(x), 0.0);
        black_box(&out);
    }
}

/// Wall time per operation: the fastest of batches of 1000 (on a loaded machine the fastest
/// batch is the one that ran without being preempted), and the mean over all of them.
fn timed(name: &str, f: impl FnOnce()) {
    let t = Instant::now();
    f();
    let ns = t.elapsed().as_nanos() as f64 / COUNT as f64;
    println!("{name}: {ns:.0} ns per operation (wall clock, {COUNT} operations)");
}

/// The fastest and the mean time per call of `f` over `batches` batches of 1000 calls (ns).
fn fastest_batch(batches: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut best = f64::INFINITY;
    let mut total = 0.0;
    for _ in 0..batches {
        let t = Instant::now();
        for _ in 0..1000 {
            f();
        }
        let ns = t.elapsed().as_nanos() as f64 / 1000.0;
        best = best.min(ns);
        total += ns;
    }
    (best, total / batches as f64)
}

fn main() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let spec = ControllerSpec::resolve("B").expect("B");
    let mut source = InternalController::new(
        reference_controller(&spec, plant.step_s, 2.5).expect("design"),
        &rotorhil_plant::manifest::manifest(&rig),
    )
    .expect("the RK-4 manifest has both axes");
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let speed = 2000.0 * std::f64::consts::TAU / 60.0;
    let mut state = plant.initial_state(speed);
    let mut stepper = Stepper::new(&plant, &options);
    let mut commands = Vec::with_capacity(COUNT as usize);
    // Past the start-up transient (as in benches/lockstep.rs).
    for _ in 0..20_000 {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
    }
    // The plant alone on the same trajectory: the tick's commands replayed on a copy of the
    // levitated state (the plant is deterministic, so the path is the tick's own).
    let replay_start = state.clone();
    let mut replayed = replay_start.clone();
    timed("lockstep tick (internal:B)", || {
        measure_ticks(&mut stepper, &mut state, &mut source, &mut commands)
    });
    timed("plant sense + step (same trajectory)", || {
        measure_plant_sense_step(&plant, &mut replayed, &commands)
    });
    assert_eq!(
        replayed.x, state.x,
        "the replay follows the tick's trajectory"
    );
    let n = plant.state_count();
    let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 * 1e-3);
    let x = DVector::from_element(n, 1.0);
    let mut out = DVector::zeros(n);
    timed(&format!("bare nalgebra gemv {n}x{n}"), || {
        measure_matvec(&a, &x, &mut out)
    });
    timed(&format!("bare mat_vec kernel {n}x{n}"), || {
        measure_kernel(&a, &x, &mut out)
    });
    // The step of benches/lockstep.rs and the plant's benches/step.rs: open loop, reduced.
    let m = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("model");
    let linear = DiscretePlant::zoh(&Lti::open_loop(&m, &rig).expect("lti"), speed, 50e-6);
    let mut linear_state = LinearState::zeros(&linear);
    linear_state.x[0] = 1e-6;
    let u = DVector::from_element(linear.gamma.ncols(), 1e-3);
    timed("DiscretePlant step + output (reduced)", || {
        measure_discrete_step(&linear, &mut linear_state, &u)
    });
    // Timing by fastest batch (continuing the same levitated run; the plant alone replays the
    // commands of a stretch of the run recorded into `commands`).
    let (tick_best, tick_mean) = fastest_batch(200, || {
        black_box(stepper.tick(&mut state, &mut source, &mut |_, _| {}));
    });
    println!("tick: fastest batch {tick_best:.0} ns, mean {tick_mean:.0} ns");
    let mut k = commands.len();
    let start = replay_start;
    let (plant_best, plant_mean) = fastest_batch(200, || {
        if k == commands.len() {
            // Back to the start of the recorded stretch (a clone every 10 batches: noise).
            replayed = start.clone();
            k = 0;
        }
        black_box(plant.sense(&mut replayed));
        plant.step(&mut replayed, black_box(&commands[k]));
        k += 1;
    });
    println!("plant sense + step: fastest batch {plant_best:.0} ns, mean {plant_mean:.0} ns");
    let (mv_best, mv_mean) = fastest_batch(200, || {
        out.gemv(1.0, &a, black_box(&x), 0.0);
        black_box(&out);
    });
    println!("bare nalgebra gemv {n}x{n}: fastest batch {mv_best:.0} ns, mean {mv_mean:.0} ns");
    println!("digest {}", stepper.finish(&state).sensor_digest);
}
