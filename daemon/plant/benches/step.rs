//! One plant step (reduced and full-order FE rig model, open loop at 2000 rpm: `Φ x + Γ u`
//! then `y = C x`) beside bare dense matrix-vector products of the state size: nalgebra's
//! `gemv` (what the step used before) and the step's own kernel `discrete::mat_vec` (the fair
//! floor: the step does `(n(n + 9) + 12 n) / n²` times its multiply-adds, 1.7 at n = 30).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use rotorhil_plant::discrete::{mat_vec, DiscretePlant, PlantState};
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;

fn bench_step(c: &mut Criterion) {
    let rig = Rig::builtin().expect("rig");
    let speed = 2000.0 * std::f64::consts::TAU / 60.0;
    for (name, full) in [("reduced", false), ("full_order", true)] {
        let m = MechanicalModel::finite_element(&rig, Supports::Supported, full).expect("model");
        let plant = DiscretePlant::zoh(&Lti::open_loop(&m, &rig).expect("lti"), speed, 50e-6);
        let n = plant.phi.nrows();
        let mut state = PlantState::zeros(&plant);
        state.x[0] = 1e-6;
        let u = DVector::from_element(plant.gamma.ncols(), 1e-3);
        let mut y = DVector::zeros(plant.c.nrows());
        c.bench_function(&format!("plant_step_{name}_{n}_states"), |b| {
            b.iter(|| {
                plant.step(&mut state, black_box(&u));
                plant.output(&state, &mut y);
                black_box(&y);
            })
        });
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 * 1e-3);
        let x = DVector::from_element(n, 1.0);
        let mut out = DVector::zeros(n);
        c.bench_function(&format!("bare_matvec_{n}"), |b| {
            b.iter(|| {
                out.gemv(1.0, &a, black_box(&x), 0.0);
                black_box(&out);
            })
        });
        c.bench_function(&format!("bare_mat_vec_kernel_{n}"), |b| {
            b.iter(|| {
                mat_vec(out.as_mut_slice(), &a, black_box(x.as_slice()), None);
                black_box(&out);
            })
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
