//! Linear recovery throughput: 79,872 samples (156 s at 512 Hz, the thesis's Chalma record
//! length) of exact quarter-car accelerations on a G-class road, recovered with the thesis
//! gains and the linear hold. Reports samples per second (criterion's throughput).
//!
//! `cargo bench --bench recovery`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use roadrec::linear::models::QuarterCarParams;
use roadrec::linear::recovery::{Gains, LinearRecovery, simulate};
use roadrec::road::iso8608::{IsoRoad, RoadClass};
use roadrec::signal::Hold;
use std::hint::black_box;

const SAMPLES: usize = 79_872;
const RATE_HZ: f64 = 512.0;
const SPEED_MPS: f64 = 10.0;

fn recovery(c: &mut Criterion) {
    let length = (SAMPLES - 1) as f64 * SPEED_MPS / RATE_HZ;
    let profile = IsoRoad::for_class(RoadClass::Class(6), 5).generate(length, SPEED_MPS / RATE_HZ).expect("road");
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).expect("time grid");
    assert_eq!(road.elevation_m.len(), SAMPLES);
    let ss = QuarterCarParams::default().model().expect("model").state_space();
    let accelerations = simulate(&ss, &road.elevation_m, 1, RATE_HZ, Hold::Linear).expect("simulate").outputs;
    let recovery = LinearRecovery::new(&ss, &Gains::thesis_quarter_car(), RATE_HZ, Hold::Linear).expect("recovery");
    // output buffer allocated once: the measured loop allocates nothing
    let mut out = Vec::with_capacity(SAMPLES);
    let mut group = c.benchmark_group("linear_recovery");
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.bench_function("quarter_car_79872_samples", |b| {
        b.iter(|| {
            recovery.recover_into(black_box(&accelerations), 2, &mut out).expect("recover");
            black_box(out[SAMPLES - 1])
        })
    });
    group.finish();
    // set-up cost, paid once per recording: eq. 4.9, its poles (stability check) and the
    // 9x9 block matrix exponential
    c.bench_function("linear_recovery/discretise_recovery_system", |b| {
        b.iter(|| LinearRecovery::new(black_box(&ss), &Gains::thesis_quarter_car(), RATE_HZ, Hold::Linear).expect("recovery"))
    });
}

criterion_group!(benches, recovery);
criterion_main!(benches);
