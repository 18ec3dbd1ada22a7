//! The collocation's error control (`--method radau`, [`SolverConfig::radau_error_control`])
//! against an analytic solution with kinks inside the sample intervals, as a damper table's
//! kinks fall: `y' = |sin(w t)|`, whose right-hand side has a slope jump of `2 w` wherever
//! `sin(w t)` crosses zero, `y(t) = (2 floor(w t / pi) + 1 - cos(w t mod pi)) / w`.

use roadrec_coupling::integrate::{Method, SolverConfig, System, integrate};

const RATE_HZ: f64 = 512.0;

/// `y' = |sin(w t)|` from `y(0) = 0`.
struct Kinked {
    w: f64,
}

impl System for Kinked {
    fn states(&self) -> usize {
        1
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.0]
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        vec![config.atol]
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dy: &mut [f64]) {
        dy[0] = (self.w * t).sin().abs();
    }
    fn channels(&self) -> Vec<String> {
        vec!["y_m".into()]
    }
    fn record(&mut self, _t: f64, y: &[f64], _dy: &mut [f64], out: &mut [f64]) {
        out[0] = y[0];
    }
}

fn exact(w: f64, t: f64) -> f64 {
    let x = w * t;
    let half_periods = (x / std::f64::consts::PI).floor();
    (2.0 * half_periods + 1.0 - (x - half_periods * std::f64::consts::PI).cos()) / w
}

/// Max error of one run over 1 s, and its statistics.
fn run(error_control: bool, steps_per_sample: usize) -> (f64, roadrec_coupling::integrate::Statistics) {
    // 7.3 Hz: 14.6 kinks a second, none on the sample grid
    let w = 2.0 * std::f64::consts::PI * 7.3;
    let config = SolverConfig {
        method: Method::Radau,
        rtol: 1e-8,
        atol: 1e-8,
        radau_steps_per_sample: steps_per_sample,
        radau_error_control: error_control,
        ..SolverConfig::default()
    };
    let samples = 513;
    let run = integrate(&mut Kinked { w }, samples, RATE_HZ, &config, &mut |_| {}).unwrap();
    let y = run.channel("y_m").unwrap();
    let error = y.iter().enumerate().map(|(k, v)| (v - exact(w, k as f64 / RATE_HZ)).abs()).fold(0.0, f64::max);
    (error, run.statistics)
}

/// Fixed steps cannot follow a kink inside a step (order five drops to the kink's own); the
/// error estimate finds the intervals that hold one and solves them at 4 and 16 times the
/// steps. Measured: fixed one step per sample 1.3e-8... see the assertions' comments.
#[test]
fn error_control_refines_the_intervals_that_hold_a_kink() {
    let (fixed, fixed_stats) = run(false, 1);
    let (controlled, stats) = run(true, 1);
    println!("fixed: {fixed:.3e} ({fixed_stats:?}); controlled: {controlled:.3e} ({stats:?})");
    assert_eq!(fixed_stats.number_of_steps, 512);
    assert_eq!(fixed_stats.number_of_error_test_failures, 0);
    // 14 kinks in the second: the intervals refined are those, not all of them
    let rejected = stats.number_of_error_test_failures;
    assert!((14..=3 * 15).contains(&rejected), "{rejected} intervals refined");
    assert!(stats.number_of_steps > 512 && stats.number_of_steps < 512 + 16 * rejected, "{stats:?}");
    assert!(controlled < fixed / 10.0, "controlled {controlled:e} against fixed {fixed:e}");
}
