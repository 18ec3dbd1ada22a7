//! Multibody stages: assembly, one right-hand-side-sized evaluation (forces, constraint
//! Jacobian), and 25 s of ISO 8608 class C road with the MacPherson corner at rtol 1e-6 (the
//! issue's benchmark; simulated seconds per wall second = 25 / reported time).
//!
//! `cargo bench --bench multibody`

use criterion::{Criterion, criterion_group, criterion_main};
use roadrec::multibody::dynamics::{SolverConfig, simulate};
use roadrec::multibody::forces::{Inputs, applied_into};
use roadrec::multibody::{Mechanism, models, parse};
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use std::hint::black_box;

fn multibody(c: &mut Criterion) {
    let description = parse(models::MACPHERSON, "macpherson.urdf").expect("model");
    c.bench_function("multibody/parse_and_assemble_macpherson", |b| {
        b.iter(|| Mechanism::assemble(&parse(black_box(models::MACPHERSON), "m").expect("parse")).expect("assemble"))
    });
    let m = Mechanism::assemble(&description).expect("assemble");
    let design = m.design();
    let velocity = vec![0.01; 6 * m.moving()];
    let mut out = Vec::new();
    c.bench_function("multibody/forces_and_constraint_jacobian_macpherson", |b| {
        b.iter(|| {
            applied_into(&m, black_box(&design), &velocity, &Inputs::default(), &mut out);
            black_box(m.constraint_jacobian(&design))
        })
    });
    let rate = 512.0;
    let road =
        IsoRoad::for_class(RoadClass::Class(2), 8608).generate(250.0, 10.0 / rate).expect("road").on_time_grid(10.0, rate).expect("grid");
    let mut group = c.benchmark_group("multibody_simulation");
    group.sample_size(10);
    group.bench_function("macpherson_iso_c_25s_rtol_1e-6", |b| {
        b.iter(|| simulate(&m, black_box(&road.elevation_m), rate, &SolverConfig::default()).expect("simulate"))
    });
    group.finish();
}

criterion_group!(benches, multibody);
criterion_main!(benches);
