//! Lockstep throughput with the internal controller: one `Stepper::tick` (events, sensors
//! with noise and ADC, digest, statistics, controller B, command check, plant step) on the
//! default rig at 2000 rpm. 1 / (time per tick) is the lockstep step rate.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::lockstep::{InternalController, LockstepOptions, Stepper};

fn bench_lockstep(c: &mut Criterion) {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let spec = ControllerSpec::resolve("B").expect("B");
    let mut source =
        InternalController(reference_controller(&spec, plant.step_s, 2.5).expect("design"));
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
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

criterion_group!(benches, bench_lockstep);
criterion_main!(benches);
