//! ISO 8608 road classes and random profiles by harmonic superposition.
//!
//! Displacement PSD `G_d(n) = G_d(n0) (n / n0)^-w`, `n0 = 0.1` cycles/m, waviness `w = 2` by
//! default. Class `k` (A = 0 .. H = 7) has geometric mean `G_d(n0) = 16e-6 * 4^k` m^3 and the
//! boundary between classes `k` and `k + 1` lies at `32e-6 * 4^k` m^3 (ISO 8608:2016 Table 2;
//! thesis Table 2.1).
//!
//! The generator sums `N` cosines `z(x) = sum_i A_i cos(2 pi n_i x + phi_i) - z(0)` with
//! `n_i = n_min + (i + 1/2) dn`, `dn = (n_max - n_min) / N`, `A_i = sqrt(2 G_d(n_i) dn)` (so the
//! variance is `sum G_d(n_i) dn`, the band integral of the PSD), phases uniform on `[0, 2 pi)`
//! from a ChaCha8 stream seeded with `seed`. By default `N = ceil((n_max - n_min) L)`: one
//! harmonic per frequency bin of the profile length. Subtracting `z(0)` makes the profile start
//! at 0.
//!
//! The sum is evaluated on the sample grid `x_k = k dx` by the chirp-z transform (Bluestein
//! 1970): with `a = (n_min + dn / 2) dx` and `b = dn dx` the phase of harmonic `i` at sample `k`
//! is `2 pi (a k + b i k) + phi_i`, and `i k = (i^2 + k^2 - (k - i)^2) / 2` turns the sum over
//! `i` into one convolution, three FFTs of length `>= N + K - 1`: `O((N + K) log(N + K))`
//! instead of the direct sum's `N K` (an hour of road at 2 cm is `1e5` harmonics by `1.8e6`
//! samples: minutes directly, a fraction of a second here). The chirp phases `b m^2 / 2` are
//! reduced modulo one turn exactly (FMA two-products), so the result matches the direct sum to
//! rounding of the FFT (`~1e-15` of the amplitude). The same seed gives the same road, bit for
//! bit, on one machine; across platforms to that rounding (FFT kernels differ by CPU).

use crate::{Profile, RoadError, check_positive};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use serde::Serialize;
use std::f64::consts::PI;

/// ISO 8608 reference spatial frequency, cycles/m.
pub const N0_CYCLES_PER_M: f64 = 0.1;
/// Default lower end of the generated band, cycles/m (ISO 8608 band, 91 m wavelength).
pub const DEFAULT_N_MIN: f64 = 0.011;
/// Default upper end of the generated band, cycles/m (ISO 8608 band, 0.35 m wavelength).
pub const DEFAULT_N_MAX: f64 = 2.83;
/// Samples between re-anchoring the cosine recurrence on libm (keeps its drift below 1e-13).
pub const REANCHOR_SAMPLES: usize = 256;

const CLASS_LETTERS: [char; 8] = ['A', 'B', 'C', 'D', 'E', 'F', 'G', 'H'];

/// An ISO 8608 class (A..H) or the boundary between two adjacent classes (A-B..G-H).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum RoadClass {
    /// Class by index, A = 0 .. H = 7.
    Class(u8),
    /// Boundary between class `k` and `k + 1`, `k` = 0 (A-B) .. 6 (G-H).
    Boundary(u8),
}

impl RoadClass {
    /// Parses "A".."H" or "A-B".."G-H" (case-insensitive).
    ///
    /// # Errors
    /// [`RoadError::UnknownClass`].
    pub fn parse(name: &str) -> Result<Self, RoadError> {
        let upper = name.trim().to_ascii_uppercase();
        let index = |c: char| CLASS_LETTERS.iter().position(|&l| l == c).map(|i| i as u8);
        let chars: Vec<char> = upper.chars().collect();
        match chars.as_slice() {
            [c] => index(*c).map(RoadClass::Class),
            [a, '-', b] => match (index(*a), index(*b)) {
                (Some(i), Some(j)) if j == i + 1 => Some(RoadClass::Boundary(i)),
                _ => None,
            },
            _ => None,
        }
        .ok_or_else(|| RoadError::UnknownClass(name.to_string()))
    }

    /// `G_d(n0)`, m^3: the class's geometric mean, or the boundary value.
    pub fn gd_n0_m3(self) -> f64 {
        match self {
            RoadClass::Class(k) => 16e-6 * 4f64.powi(k as i32),
            RoadClass::Boundary(k) => 32e-6 * 4f64.powi(k as i32),
        }
    }

    /// The class whose range holds `gd_n0_m3` (A below 32e-6, H from 131072e-6 up); a value
    /// exactly on a boundary belongs to the upper class.
    pub fn of_gd_n0(gd_n0_m3: f64) -> RoadClass {
        let k = (0..7).find(|&k| gd_n0_m3 < 32e-6 * 4f64.powi(k)).unwrap_or(7);
        RoadClass::Class(k as u8)
    }

    /// Upper limit of a class's range, m^3 (`None` for H).
    pub fn upper_limit_m3(k: u8) -> Option<f64> {
        (k < 7).then(|| 32e-6 * 4f64.powi(k as i32))
    }

    /// Display name: "C" or "B-C".
    pub fn name(self) -> String {
        match self {
            RoadClass::Class(k) => CLASS_LETTERS[k as usize].to_string(),
            RoadClass::Boundary(k) => format!("{}-{}", CLASS_LETTERS[k as usize], CLASS_LETTERS[k as usize + 1]),
        }
    }
}

/// `x y` modulo 1 for an integer `y < 2^64`, to a few ulps of one turn however large `x y` is:
/// `y` is split into two exactly representable halves and each product is formed exactly
/// (the FMA two-product) before its whole turns are dropped.
fn turns(x: f64, y: u128) -> f64 {
    let mut total = 0.0;
    for part in [((y >> 32) << 32) as f64, (y & 0xffff_ffff) as f64] {
        let p = x * part;
        let rounding = x.mul_add(part, -p);
        total += (p - p.floor()) + rounding;
    }
    total - total.floor()
}

/// `z_k = sum_i A_i cos(2 pi (a k + b i k) + phi_i)` for `k < samples` by the chirp-z transform
/// (module documentation); `a`, `b` in turns per sample.
fn superpose(amplitudes: &[f64], phases: &[f64], a: f64, b: f64, samples: usize) -> Vec<f64> {
    use rustfft::FftPlanner;
    use rustfft::num_complex::Complex;
    let unit = |t: f64| Complex::new(libm::cos(2.0 * PI * t), libm::sin(2.0 * PI * t));
    let n = amplitudes.len();
    let size = (n + samples - 1).next_power_of_two();
    // chirp(m) = exp(i pi b m^2)
    let chirp: Vec<Complex<f64>> = (0..n.max(samples)).map(|m| unit(turns(0.5 * b, (m as u128) * (m as u128)))).collect();
    let mut u = vec![Complex::new(0.0, 0.0); size];
    for i in 0..n {
        u[i] = Complex::new(amplitudes[i] * libm::cos(phases[i]), amplitudes[i] * libm::sin(phases[i])) * chirp[i];
    }
    // conj(chirp(m)) for m in -(n - 1) ..= samples - 1, wrapped: the linear convolution's lags
    let mut v = vec![Complex::new(0.0, 0.0); size];
    for m in 0..samples {
        v[m] = chirp[m].conj();
    }
    for m in 1..n {
        v[size - m] = chirp[m].conj();
    }
    let mut planner = FftPlanner::new();
    let forward = planner.plan_fft_forward(size);
    forward.process(&mut u);
    forward.process(&mut v);
    for (x, y) in u.iter_mut().zip(&v) {
        *x *= *y;
    }
    planner.plan_fft_inverse(size).process(&mut u);
    let scale = 1.0 / size as f64;
    (0..samples).map(|k| (unit(turns(a, k as u128)) * chirp[k] * u[k]).re * scale).collect()
}

/// ISO 8608 random-road generator settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IsoRoad {
    /// (m^3) `G_d(n0)`; the class's value by default.
    pub gd_n0_m3: f64,
    /// (default: 2) PSD slope `w`.
    pub waviness: f64,
    /// (default: 0.011 cycles/m) lowest generated spatial frequency.
    pub n_min_cycles_per_m: f64,
    /// (default: 2.83 cycles/m) highest generated spatial frequency.
    pub n_max_cycles_per_m: f64,
    /// (default: one per bin of the profile length) number of harmonics.
    pub harmonics: Option<usize>,
    /// Seed of the phase stream.
    pub seed: u64,
}

impl IsoRoad {
    /// Generator for a class (or boundary) with the ISO defaults.
    pub fn for_class(class: RoadClass, seed: u64) -> Self {
        Self::for_gd_n0(class.gd_n0_m3(), seed)
    }

    /// Generator for any `G_d(n0)` with the ISO defaults.
    pub fn for_gd_n0(gd_n0_m3: f64, seed: u64) -> Self {
        IsoRoad { gd_n0_m3, waviness: 2.0, n_min_cycles_per_m: DEFAULT_N_MIN, n_max_cycles_per_m: DEFAULT_N_MAX, harmonics: None, seed }
    }

    /// `G_d(n)` of this road, m^3.
    pub fn psd_m3(&self, n_cycles_per_m: f64) -> f64 {
        self.gd_n0_m3 * (n_cycles_per_m / N0_CYCLES_PER_M).powf(-self.waviness)
    }

    /// Generates `length_m` of road sampled every `step_m`, starting at distance 0, elevation 0.
    ///
    /// # Errors
    /// Non-positive or non-finite settings, `n_max` at or above the grid's Nyquist frequency
    /// `1 / (2 step_m)`, fewer than 2 samples.
    pub fn generate(&self, length_m: f64, step_m: f64) -> Result<Profile, RoadError> {
        check_positive("gd_n0_m3", self.gd_n0_m3)?;
        check_positive("length_m", length_m)?;
        check_positive("step_m", step_m)?;
        check_positive("n_min_cycles_per_m", self.n_min_cycles_per_m)?;
        if !self.waviness.is_finite() {
            return Err(RoadError::InvalidParameter { name: "waviness", value: self.waviness, expected: "a finite number" });
        }
        if self.n_max_cycles_per_m.is_nan() || self.n_max_cycles_per_m <= self.n_min_cycles_per_m {
            return Err(RoadError::InvalidParameter {
                name: "n_max_cycles_per_m",
                value: self.n_max_cycles_per_m,
                expected: "above n_min_cycles_per_m",
            });
        }
        if self.n_max_cycles_per_m >= 0.5 / step_m {
            return Err(RoadError::InvalidParameter {
                name: "step_m",
                value: step_m,
                expected: "below 1 / (2 n_max): the grid must resolve the band",
            });
        }
        let samples = crate::profile::grid_samples(length_m, step_m)?;
        if samples < 2 {
            return Err(RoadError::InvalidParameter { name: "length_m", value: length_m, expected: "at least one sample interval" });
        }
        let band = self.n_max_cycles_per_m - self.n_min_cycles_per_m;
        let harmonics = self.harmonics.unwrap_or_else(|| (band * length_m).ceil() as usize).max(1);
        let dn = band / harmonics as f64;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let (amplitudes, phases): (Vec<f64>, Vec<f64>) = (0..harmonics)
            .map(|i| {
                let n = self.n_min_cycles_per_m + (i as f64 + 0.5) * dn;
                // 53 random bits -> [0, 1): independent of rand's float conversion
                let phase = 2.0 * PI * ((rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64));
                ((2.0 * self.psd_m3(n) * dn).sqrt(), phase)
            })
            .unzip();
        let a_turns = (self.n_min_cycles_per_m + 0.5 * dn) * step_m;
        let mut elevation = superpose(&amplitudes, &phases, a_turns, dn * step_m, samples);
        let z0 = elevation[0];
        for z in &mut elevation {
            *z -= z0;
        }
        Profile::uniform(0.0, step_m, elevation)
    }

    /// Variance of the generated road, m^2: `sum_i G_d(n_i) dn` for the harmonics used on
    /// `length_m` (before the start offset is removed).
    pub fn variance_m2(&self, length_m: f64) -> f64 {
        let band = self.n_max_cycles_per_m - self.n_min_cycles_per_m;
        let harmonics = self.harmonics.unwrap_or_else(|| (band * length_m).ceil() as usize).max(1);
        let dn = band / harmonics as f64;
        (0..harmonics).map(|i| self.psd_m3(self.n_min_cycles_per_m + (i as f64 + 0.5) * dn) * dn).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_values_match_iso_8608() {
        assert_eq!(RoadClass::parse("C").unwrap().gd_n0_m3(), 256e-6);
        assert_eq!(RoadClass::parse("b-c").unwrap().gd_n0_m3(), 128e-6);
        assert_eq!(RoadClass::parse("G").unwrap().gd_n0_m3(), 65536e-6);
        assert_eq!(RoadClass::parse("D-E").unwrap().name(), "D-E");
        assert!(RoadClass::parse("B-D").is_err());
        assert!(RoadClass::parse("Z").is_err());
        assert_eq!(RoadClass::of_gd_n0(256e-6), RoadClass::Class(2));
        assert_eq!(RoadClass::of_gd_n0(128e-6), RoadClass::Class(2));
        assert_eq!(RoadClass::of_gd_n0(1.0), RoadClass::Class(7));
    }

    /// The sample variance of a generated road equals the band integral of its PSD: with one
    /// harmonic per bin the cosines are orthogonal over the length up to end effects, so the
    /// tolerance is statistical: 10 % for 250 m (the lowest harmonics hold most of the power
    /// and are not exactly orthogonal on the record).
    #[test]
    fn variance_matches_psd_integral() {
        for seed in [1, 2, 3] {
            let generator = IsoRoad::for_class(RoadClass::Class(2), seed);
            let road = generator.generate(1000.0, 0.05).unwrap();
            let n = road.len() as f64;
            let mean = road.elevation_m.iter().sum::<f64>() / n;
            let var = road.elevation_m.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / n;
            let want = generator.variance_m2(1000.0);
            assert!((var / want - 1.0).abs() < 0.10, "seed {seed}: variance {var} vs {want}");
        }
    }

    /// The chirp-z evaluation agrees with the direct sum of the cosines.
    #[test]
    fn chirp_z_matches_direct_sum() {
        let mut generator = IsoRoad::for_gd_n0(1e-4, 7);
        generator.harmonics = Some(5);
        let road = generator.generate(50.0, 0.02).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let dn = (DEFAULT_N_MAX - DEFAULT_N_MIN) / 5.0;
        let harmonics: Vec<(f64, f64, f64)> = (0..5)
            .map(|i| {
                let n = DEFAULT_N_MIN + (i as f64 + 0.5) * dn;
                let phase = 2.0 * PI * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
                (n, (2.0 * generator.psd_m3(n) * dn).sqrt(), phase)
            })
            .collect();
        let direct = |x: f64| harmonics.iter().map(|&(n, a, p)| a * (2.0 * PI * n * x + p).cos()).sum::<f64>();
        for (k, &z) in road.elevation_m.iter().enumerate() {
            let x = k as f64 * 0.02;
            // FFT rounding, ~1e-15 of the ~1e-2 m amplitudes; 1e-14 m leaves a margin of ten
            assert!((z - (direct(x) - direct(0.0))).abs() < 1e-14, "k {k}");
        }
    }

    /// A long grid with many harmonics (the convolution's wrap and large chirp indices), checked at
    /// spot samples against the direct sum with each phase reduced to turns exactly.
    #[test]
    fn chirp_z_matches_direct_sum_on_long_roads() {
        let generator = IsoRoad::for_gd_n0(256e-6, 11);
        let (length, step) = (2000.0, 0.02);
        let road = generator.generate(length, step).unwrap();
        let band = DEFAULT_N_MAX - DEFAULT_N_MIN;
        let harmonics = (band * length).ceil() as usize;
        let dn = band / harmonics as f64;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let terms: Vec<(f64, f64)> = (0..harmonics)
            .map(|i| {
                let n = DEFAULT_N_MIN + (i as f64 + 0.5) * dn;
                let phase = 2.0 * PI * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
                ((2.0 * generator.psd_m3(n) * dn).sqrt(), phase)
            })
            .collect();
        let (a, b) = ((DEFAULT_N_MIN + 0.5 * dn) * step, dn * step);
        let direct = |k: usize| {
            terms
                .iter()
                .enumerate()
                .map(|(i, &(amp, p))| amp * (2.0 * PI * (turns(a, k as u128) + turns(b, (i * k) as u128)) + p).cos())
                .sum::<f64>()
        };
        let z0 = direct(0);
        let last = road.len() - 1;
        for k in [1, 2, 997, 12_345, 50_000, 77_777, last - 1, last] {
            // rounding of 5636 terms and of the FFT, ~1e-15 m each on a few-cm road
            assert!((road.elevation_m[k] - (direct(k) - z0)).abs() < 1e-13, "k {k}: {} vs {}", road.elevation_m[k], direct(k) - z0);
        }
    }

    #[test]
    fn same_seed_same_road() {
        let a = IsoRoad::for_class(RoadClass::Class(3), 42).generate(30.0, 0.1).unwrap();
        let b = IsoRoad::for_class(RoadClass::Class(3), 42).generate(30.0, 0.1).unwrap();
        let c = IsoRoad::for_class(RoadClass::Class(3), 43).generate(30.0, 0.1).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
