//! Lockstep throughput with the internal controller, and the plant step beside a bare
//! mat-vec, in one run (`cargo bench -p rotorhil-rt --bench lockstep`):
//! - `lockstep/tick_internal_controller_b`: one `Stepper::tick` (events, sensors with noise
//!   and ADC, digest, statistics, controller B, command check, plant step) on the default rig
//!   at 2000 rpm; 1 / (time per tick) is the lockstep step rate;
//! - `step/plant_step_reduced_30_states`: `DiscretePlant::step` + `output` of the same rig's
//!   reduced model (`Φ x + Γ u`, 30 × 39, then `y = C x`, 12 × 30);
//! - `step/bare_gemv_30`: nalgebra's `gemv` of a 30 × 30 matrix (what the plant used before);
//! - `step/bare_mat_vec_30`: the plant's own kernel (`discrete::mat_vec`) on a 30 × 30 matrix,
//!   the fair floor: the step does (30·39 + 12·30)/(30·30) = 1.7 times its multiply-adds.
//!
//! For instruction counts, robust to machine load, see `benches/tick_instructions.rs`.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{DMatrix, DVector};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::discrete::{mat_vec, DiscretePlant, PlantState as LinearState};
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::lockstep::{InternalController, LockstepOptions, Stepper};

fn bench_lockstep(c: &mut Criterion) {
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
    let mut state = plant.initial_state(2000.0 * std::f64::consts::TAU / 60.0);
    let mut stepper = Stepper::new(&plant, &options);
    // Past the start-up transient, so the steady path is what is measured.
    for _ in 0..20_000 {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
    }
    let mut group = c.benchmark_group("lockstep");
    group.throughput(Throughput::Elements(1));
    group.bench_function("tick_internal_controller_b", |b| {
        b.iter(|| stepper.tick(&mut state, &mut source, &mut |_, _| {}))
    });
    group.finish();
}

fn bench_step(c: &mut Criterion) {
    let rig = Rig::builtin().expect("rig");
    let speed = 2000.0 * std::f64::consts::TAU / 60.0;
    let m = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("model");
    let plant = DiscretePlant::zoh(&Lti::open_loop(&m, &rig).expect("lti"), speed, 50e-6);
    let n = plant.phi.nrows();
    let mut state = LinearState::zeros(&plant);
    state.x[0] = 1e-6;
    let u = DVector::from_element(plant.gamma.ncols(), 1e-3);
    let mut y = DVector::zeros(plant.c.nrows());
    let mut group = c.benchmark_group("step");
    group.bench_function(format!("plant_step_reduced_{n}_states"), |b| {
        b.iter(|| {
            plant.step(&mut state, black_box(&u));
            plant.output(&state, &mut y);
            black_box(&y);
        })
    });
    let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 * 1e-3);
    let x = DVector::from_element(n, 1.0);
    let mut out = DVector::zeros(n);
    group.bench_function(format!("bare_gemv_{n}"), |b| {
        b.iter(|| {
            out.gemv(1.0, &a, black_box(&x), 0.0);
            black_box(&out);
        })
    });
    group.bench_function(format!("bare_mat_vec_{n}"), |b| {
        b.iter(|| {
            mat_vec(out.as_mut_slice(), &a, black_box(x.as_slice()), None);
            black_box(&out);
        })
    });
    group.finish();
}

criterion_group!(benches, bench_lockstep, bench_step);
criterion_main!(benches);
