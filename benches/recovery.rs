//! Linear recovery throughput: 79,872 samples (156 s at 512 Hz, the thesis's Chalma record
//! length) of exact quarter-car accelerations on a G-class road, recovered with the thesis
//! gains and the linear hold. Reports samples per second (criterion's throughput).
//!
//! The same recording streamed from a CSV file to a CSV file (`recover` on a long recording):
//! reading, checking, recovering and writing, per sample.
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

/// File to file, as `roadrec recover --model quarter-car` streams it: `time_s,body_acc_mps2,
/// wheel_acc_mps2` in, `time_s,road_m` out.
fn streamed(c: &mut Criterion) {
    use roadrec::files::RecordingStream;
    use roadrec::linear::recovery::RecoveryStepper;
    use roadrec::road::io::CsvWriter;
    let length = (SAMPLES - 1) as f64 * SPEED_MPS / RATE_HZ;
    let profile = IsoRoad::for_class(RoadClass::Class(2), 5).generate(length, SPEED_MPS / RATE_HZ).expect("road");
    let road = profile.on_time_grid(SPEED_MPS, RATE_HZ).expect("time grid");
    let ss = QuarterCarParams::default().model().expect("model").state_space();
    let accelerations = simulate(&ss, &road.elevation_m, 1, RATE_HZ, Hold::Linear).expect("simulate").outputs;
    let dir = tempfile::tempdir().expect("temporary directory");
    let (input, output) = (dir.path().join("acc.csv"), dir.path().join("rec.csv"));
    let names: Vec<String> = ["time_s", "body_acc_mps2", "wheel_acc_mps2"].map(String::from).to_vec();
    let mut writer = CsvWriter::create(&input, &names).expect("create");
    for (k, pair) in accelerations.chunks_exact(2).enumerate() {
        writer.row(&[k as f64 / RATE_HZ, pair[0], pair[1]]).expect("row");
    }
    writer.finish().expect("finish");
    let recovery = LinearRecovery::new(&ss, &Gains::thesis_quarter_car(), RATE_HZ, Hold::Linear).expect("recovery");
    let mut group = c.benchmark_group("streamed_recovery");
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.sample_size(20);
    group.bench_function("quarter_car_79872_samples_file_to_file", |b| {
        b.iter(|| {
            let mut stream = RecordingStream::open(&input, &names[1..]).expect("open");
            let mut stepper = recovery.stepper();
            let mut out = CsvWriter::create(&output, &["time_s".to_string(), "road_m".to_string()]).expect("create");
            while let Some(s) = stream.next_sample().expect("sample") {
                let road = stepper.step(s.channels)[0];
                out.row(&[s.time_s, road]).expect("row");
            }
            out.finish().expect("finish");
        })
    });
    group.finish();
}

criterion_group!(benches, recovery, streamed);
criterion_main!(benches);
