//! The modal analyses on the rig's FE model, open loop (bushing + AMB K_x), as the CLI runs
//! them: `modes` at 2000 rpm, full order and reduced, and a Campbell diagram over 300 speeds
//! (0–15 000 rpm, 1000 Hz, ζ ≤ 0.5: the `rotorhil campbell` defaults).
//!
//! `cargo bench -p rotorhil-plant --bench modal` (the Campbell runs on every core through rayon;
//! `RAYON_NUM_THREADS=1` for one thread).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rotorhil_plant::campbell::{campbell, CampbellOptions, RAD_PER_S_PER_RPM};
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::modes::modes;
use rotorhil_plant::rig::Rig;

fn bench_modal(c: &mut Criterion) {
    let rig = Rig::builtin().expect("rig");
    for (name, full) in [("reduced", false), ("full_order", true)] {
        let m = MechanicalModel::finite_element(&rig, Supports::Supported, full).expect("model");
        let lti = Lti::mechanical(&m).expect("lti");
        let n = lti.state_count();
        let mut group = c.benchmark_group(format!("modal_{name}_{n}_states"));
        group.sample_size(10);
        group.bench_function("modes_2000rpm", |b| {
            b.iter(|| modes(black_box(&lti), 2000.0 * RAD_PER_S_PER_RPM).expect("modes"))
        });
        let points = 300;
        let options = CampbellOptions {
            max_speed_rpm: 15_000.0,
            points,
            max_frequency_hz: 1000.0,
            max_damping_ratio: 0.5,
        };
        group.bench_function(format!("campbell_{points}_points"), |b| {
            b.iter(|| campbell(black_box(&lti), &options).expect("campbell"))
        });
        group.finish();
    }
}

criterion_group!(benches, bench_modal);
criterion_main!(benches);
