//! The collocation's refinement (`--method radau`, [`SolverConfig::radau_error_control`])
//! against an analytic solution with kinks inside the sample intervals, as a damper table's
//! kinks fall: `y' = |sin(w t)|`, whose right-hand side has a slope jump of `2 w` wherever
//! `sin(w t)` crosses zero, `y(t) = (2 floor(w t / pi) + 1 - cos(w t mod pi)) / w`.

use roadrec_coupling::integrate::{CUT_FACTOR_AGE, Method, SolverConfig, Statistics, System, integrate};

const RATE_HZ: f64 = 512.0;

/// `y' = |sin(w t)|` from `y(0) = 0`, with time as the second state; `report` says where the
/// kinks are ([`System::kink_signature`]: the sign of `sin(w t)`), as the multibody corners do
/// for their damper tables.
struct Kinked {
    w: f64,
    report: bool,
}

impl System for Kinked {
    fn states(&self) -> usize {
        2
    }
    fn initial(&self) -> Vec<f64> {
        vec![0.0, 0.0]
    }
    fn absolute_tolerances(&self, config: &SolverConfig) -> Vec<f64> {
        vec![config.atol; 2]
    }
    fn locates_kinks(&self) -> bool {
        self.report
    }
    fn kink_signature(&mut self, _t: f64, y: &[f64]) -> u64 {
        u64::from(self.report && (self.w * y[1]).sin() < 0.0)
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = (self.w * y[1]).sin().abs();
        dy[1] = 1.0;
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

/// 7.3 Hz: 14.6 kinks a second, none on the sample grid.
const W: f64 = 2.0 * std::f64::consts::PI * 7.3;
/// Kinks in the first second: `sin(w t)` crosses zero at `t = k pi / w`, k = 1..14.
const KINKS: usize = 14;

/// Max error of one run over 1 s, and its statistics.
fn run(error_control: bool, steps_per_sample: usize, report: bool) -> (f64, Statistics) {
    let config = SolverConfig {
        method: Method::Radau,
        rtol: 1e-8,
        atol: 1e-8,
        radau_steps_per_sample: steps_per_sample,
        radau_error_control: error_control,
        ..SolverConfig::default()
    };
    let samples = 513;
    let run = integrate(&mut Kinked { w: W, report }, samples, RATE_HZ, &config, &mut |_| {}).unwrap();
    let y = run.channel("y_m").unwrap();
    let error = y.iter().enumerate().map(|(k, v)| (v - exact(W, k as f64 / RATE_HZ)).abs()).fold(0.0, f64::max);
    (error, run.statistics)
}

/// A located kink: the interval that holds one is solved again with the step around it split
/// at the sixteenth that holds the kink, every other interval at its one step. Until the
/// Jacobians have served `CUT_FACTOR_AGE` intervals (one Jacobian here, at the start) the step
/// is halved down to the sixteenth where its stretches' lengths are not factorised (at most 4
/// steps more: a half, a quarter, an eighth and two sixteenths); after that it is cut at the
/// sixteenth's ends (at most 2 more: the step up to the kink, the sixteenth, the step after it).
/// Each kink is seen on the predictor (the last interval's polynomial continued), so no interval
/// is solved first at its one step and then again. Measured: fixed one step per sample 8.5e-6
/// of error (see the output), located 2.6e-8, as when every kink was halved and found by a
/// first attempt.
#[test]
fn a_reported_kink_is_solved_with_short_steps_around_it_only() {
    let (fixed, fixed_stats) = run(false, 1, true);
    let (located, stats) = run(true, 1, true);
    println!("fixed: {fixed:.3e} ({fixed_stats:?}); located: {located:.3e} ({stats:?})");
    assert_eq!(fixed_stats.number_of_steps, 512);
    assert_eq!(fixed_stats.number_of_error_test_failures, 0);
    // no interval is solved again: the kinks' are planned from the predictor, and the estimate,
    // held to the tolerances, refines none of this smooth motion
    assert_eq!(stats.number_of_error_test_failures, 0, "{stats:?}");
    // the kinks at `k pi / w` in the intervals before and after the cut's age (`ceil(512 t)`)
    let halved = (1..=KINKS).filter(|&k| (k as f64 * std::f64::consts::PI / W * RATE_HZ).ceil() <= CUT_FACTOR_AGE as f64).count();
    assert_eq!(halved, 7);
    let most = 512 + 4 * halved + 2 * (KINKS - halved);
    assert!((512 + KINKS..=most).contains(&stats.number_of_steps), "{stats:?}, at most {most} steps");
    assert!(located < fixed / 50.0, "located {located:e} against fixed {fixed:e}");
}

/// Without kinks reported the error estimate finds the intervals that hold one, where it
/// exceeds the tolerances, and splits their steps into 4 and 16 (`ESTIMATE_SPLIT`).
#[test]
fn unreported_kinks_are_refined_by_the_error_estimate() {
    let (fixed, _) = run(false, 1, false);
    let (controlled, stats) = run(true, 1, false);
    println!("fixed: {fixed:.3e}; controlled: {controlled:.3e} ({stats:?})");
    let rejected = stats.number_of_error_test_failures;
    assert!((1..=3 * (KINKS + 1)).contains(&rejected), "{rejected} intervals refined");
    assert!(stats.number_of_steps > 512 && stats.number_of_steps < 512 + 16 * rejected, "{stats:?}");
    assert!(controlled < fixed / 10.0, "controlled {controlled:e} against fixed {fixed:e}");
}
