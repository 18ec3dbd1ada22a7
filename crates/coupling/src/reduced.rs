//! Reduced corners: a two-mass nonlinear quarter car derived automatically from a multibody
//! corner, with its kinematic curves, its damper through the damper's motion ratio, its preload
//! and its tire.
//!
//! **Derivation.** Let `d` be the wheel travel (wheel-centre height relative to the body, bump
//! positive, zero at design) and `z_b`, `z_w` the body and wheel-centre heights measured from
//! static equilibrium on a flat road at 0, so `d = d_eq + z_w - z_b`.
//! 1. *Suspension characteristic.* The corner is solved quasi-statically as
//!    [`roadrec_multibody::kinematics`] does (body held at design, gravity and tire off, the
//!    wheel centre held at travel `d` by one extra row): the multiplier of that row is the
//!    vertical force `W(d)` with which spring and bushings, through the linkage, push the wheel
//!    down. It is tabulated every [`TRAVEL_STEP_M`] over `+-`[`TRAVEL_RANGE_M`] and
//!    interpolated by cubic Hermite segments with central-difference slopes (C1, so the wheel
//!    rate `W'(d)` is continuous). It carries the preload: `W(d_eq) = m_s g`.
//! 2. *Damper.* Its length `L(d)` over the same sweep gives the motion ratio `r(d) = dL/dd`
//!    (negative: the damper shortens in bump); the rod speed is `L' = r(d) d'` and the
//!    tabulated tension `T(L')` acts on the travel as `-T(L') r(d)` (virtual work).
//! 3. *Masses.* The sprung mass carries the suspension's static load, `m_s = W(d_eq) / g`, so
//!    the reduced corner rests at the full corner's equilibrium travel `d_eq`; the unsprung mass
//!    is chosen so that the reduced corner's linearised wheel-hop frequency equals the full
//!    corner's (its second oscillatory mode): the arms' and strut's inertia seen at the wheel.
//! 4. *Tire.* The full corner's law `F_t = k_t (R_0 - (z_wc - w)) - c_t z_wc'`, with the static
//!    deflection `(m_s + m_u) g / k_t`.
//!
//! The equations of motion (Lagrange, `T = m_s z_b'^2 / 2 + m_u z_w'^2 / 2`):
//! `m_s z_b'' = W(d) + T(r(d) d') r(d) - m_s g` and
//! `m_u z_w'' = -W(d) - T(r(d) d') r(d) + F_t - m_u g`.
//! The sensors are `z_b''` and `z_w''`: the body translates vertically and the wheel sensor sits
//! at the wheel centre. Left out: the bushings' damping (their stiffness is in `W`), the camber
//! and scrub of the contact point, and the arms' rotary inertia beyond the effective `m_u`.

use crate::plant::{Plant, mechanism_state_space};
use crate::{CouplingError, PlantProblem};
use nalgebra::DMatrix;
use roadrec_linear::StateSpace;
use roadrec_multibody::statics::{Problem, equilibrium, ground_origin, solve};
use roadrec_multibody::{Element, Mechanism, Row};
use std::ops::Range;

/// Radau steps per sample interval for a reduced corner (`SolverConfig::radau_steps_per_sample`).
/// Its fastest mode is the wheel hop (8.4 Hz, damping ratio 0.15, on the reduced MacPherson), so
/// one Radau IIA step of 1/512 s (`omega h` = 0.1) resolves it to far below its damper table's
/// kinks, which set the error. 25 s of ISO C (seed 1), whole `recover` process, 3 -> 1 steps:
/// from the full MacPherson corner's recording 0.2202 -> 0.2261 mm max (the mismatch), from the
/// reduced corner's own 0.0105 -> 0.0129 mm; the 10 s bench 34 -> 10 ms (7.3 ms since the
/// residual reuses the last stage and the damper lookup starts from its last segment).
pub const REDUCED_STEPS_PER_SAMPLE: usize = 1;

/// Half-width of the tabulated travel, m.
pub const TRAVEL_RANGE_M: f64 = 0.12;
/// Step of the travel table, m.
pub const TRAVEL_STEP_M: f64 = 0.002;

/// A C1 cubic Hermite interpolant on a uniform grid, extrapolated linearly beyond its ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// First abscissa.
    pub start: f64,
    /// Grid step.
    pub step: f64,
    /// Values.
    pub values: Vec<f64>,
    /// Slopes (central differences; one-sided at the ends).
    pub slopes: Vec<f64>,
}

impl Curve {
    fn new(start: f64, step: f64, values: Vec<f64>) -> Self {
        let n = values.len();
        let slopes = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                (values[b] - values[a]) / ((b - a) as f64 * step)
            })
            .collect();
        Curve { start, step, values, slopes }
    }

    /// Value and slope at `x`.
    pub fn eval(&self, x: f64) -> (f64, f64) {
        self.at(&self.locate(x))
    }

    /// Where `x` falls on this curve's grid, with the cubic Hermite weights there (shared by
    /// every curve on the same grid: [`Curve::same_grid`]).
    fn locate(&self, x: f64) -> Knot {
        let n = self.values.len();
        let end = self.start + (n - 1) as f64 * self.step;
        if x <= self.start {
            return Knot::Below(x - self.start);
        }
        if x >= end {
            return Knot::Above(x - end);
        }
        // x > start: truncation is the floor
        let u = (x - self.start) / self.step;
        let i = (u as usize).min(n - 2);
        let t = u - i as f64;
        let (t2, t3) = (t * t, t * t * t);
        let value = [2.0 * t3 - 3.0 * t2 + 1.0, t3 - 2.0 * t2 + t, -2.0 * t3 + 3.0 * t2, t3 - t2];
        let slope = [6.0 * t2 - 6.0 * t, 3.0 * t2 - 4.0 * t + 1.0, -6.0 * t2 + 6.0 * t, 3.0 * t2 - 2.0 * t];
        Knot::Inside { i, value, slope }
    }

    /// Value and slope at a point located on this curve's grid.
    fn at(&self, knot: &Knot) -> (f64, f64) {
        let n = self.values.len();
        match *knot {
            Knot::Below(dx) => (self.values[0] + self.slopes[0] * dx, self.slopes[0]),
            Knot::Above(dx) => (self.values[n - 1] + self.slopes[n - 1] * dx, self.slopes[n - 1]),
            Knot::Inside { i, value: v, slope: s } => {
                let h = self.step;
                let (p0, p1, m0, m1) = (self.values[i], self.values[i + 1], self.slopes[i] * h, self.slopes[i + 1] * h);
                (v[0] * p0 + v[1] * m0 + v[2] * p1 + v[3] * m1, (s[0] * p0 + s[1] * m0 + s[2] * p1 + s[3] * m1) / h)
            }
        }
    }

    /// Whether `other` has this curve's grid (so a [`Knot`] of one is the other's).
    fn same_grid(&self, other: &Curve) -> bool {
        self.start == other.start && self.step == other.step && self.values.len() == other.values.len()
    }
}

/// A point on a [`Curve`]'s grid: beyond an end (by how much), or in cell `i` with the Hermite
/// basis weights of its value and (times the step) its slope.
enum Knot {
    Below(f64),
    Above(f64),
    Inside { i: usize, value: [f64; 4], slope: [f64; 4] },
}

/// A reduced corner (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ReducedCorner {
    /// Name: `reduced:` and the mechanism's.
    pub name: String,
    /// Sprung mass `m_s`, kg.
    pub sprung_mass_kg: f64,
    /// Effective unsprung mass `m_u`, kg.
    pub unsprung_mass_kg: f64,
    /// The spring's length `L_s(d)`, m, over travel, m.
    pub spring_length_m: Curve,
    /// The bushings' share of the suspension force on the wheel `W_b(d)`, N (the sweep's
    /// force less the spring's).
    pub bushing_force_n: Curve,
    /// The sprung mass less the body group's mass, kg: the share of the arms' weight the
    /// suspension carries (the `sprung_mass_kg` key is the body group's mass, as in the file).
    pub load_offset_kg: f64,
    /// Spring rate, N/m.
    pub spring_stiffness_n_per_m: f64,
    /// Spring free length, m.
    pub spring_free_length_m: f64,
    /// Multiplier of the damper table's forces.
    pub damper_force_scale: f64,
    /// Multiplier of the bushings' force.
    pub bushing_stiffness_scale: f64,
    /// Damper length `L(d)`, m, over travel (its slope is the motion ratio).
    pub damper_length_m: Curve,
    /// The damper's table: velocities, m/s.
    pub damper_velocity_mps: Vec<f64>,
    /// The damper's table: tensions, N.
    pub damper_force_n: Vec<f64>,
    /// Static equilibrium travel `d_eq`, m.
    pub equilibrium_travel_m: f64,
    /// Tire stiffness, N/m.
    pub tire_stiffness_n_per_m: f64,
    /// Tire damping, N s/m.
    pub tire_damping_ns_per_m: f64,
    /// Whether the tire may leave the road.
    pub lift_off: bool,
    /// Gravity, m/s^2.
    pub gravity_mps2: f64,
    /// The full corner's linearised body and wheel-hop frequencies, Hz.
    pub full_frequencies_hz: [f64; 2],
    /// The damper table's segment of the last evaluation (where the next one starts looking).
    damper_segment: Segment,
}

/// A table segment hint: state of an evaluation, not of the corner (equal whatever its value).
#[derive(Debug, Clone, Copy, Default)]
struct Segment(usize);

impl PartialEq for Segment {
    fn eq(&self, _: &Segment) -> bool {
        true
    }
}

fn plant_error(m: &Mechanism, problem: impl Into<PlantProblem>) -> CouplingError {
    crate::plant_error(&format!("reduced:{}", m.name), problem)
}

impl ReducedCorner {
    /// Derives the reduced corner of a multibody corner.
    ///
    /// # Errors
    /// A mechanism without body sensor, tire, spring or damper; a sweep that does not solve.
    pub fn derive(m: &Mechanism) -> Result<Self, CouplingError> {
        let (body_group, wheel) = roadrec_multibody::kinematics::corner(m).map_err(|e| plant_error(m, e))?;
        let tire = m.tire().ok_or_else(|| plant_error(m, PlantProblem::NoElement("tire")))?;
        let (velocity, force, ends) = m
            .elements
            .iter()
            .find_map(|e| match e {
                Element::Damper { velocity_mps, force_n, ends, .. } => Some((velocity_mps.clone(), force_n.clone(), *ends)),
                _ => None,
            })
            .ok_or_else(|| plant_error(m, PlantProblem::NoElement("damper")))?;
        let design = m.design();
        let z0 = m.point(&design, &wheel).z;
        let problem = |z: f64| Problem {
            inputs: roadrec_multibody::forces::Inputs { road_m: 0.0, gravity: false, tire: false },
            held: vec![body_group],
            extra: vec![(Row::Point { ends: [ground_origin(), wheel], axis: 2 }, z)],
        };
        let n = (TRAVEL_RANGE_M / TRAVEL_STEP_M).round() as usize;
        let count = 2 * n + 1;
        let (spring_ends, k_file, l0_file) = m
            .elements
            .iter()
            .find_map(|e| match e {
                Element::Spring { ends, stiffness_n_per_m, free_length_m, .. } => Some((*ends, *stiffness_n_per_m, *free_length_m)),
                _ => None,
            })
            .ok_or_else(|| plant_error(m, PlantProblem::NoElement("spring")))?;
        let (mut force_on_wheel, mut damper_length, mut spring_length) = (vec![0.0; count], vec![0.0; count], vec![0.0; count]);
        // continuation outwards from design in both directions
        for direction in [1.0, -1.0] {
            let mut start = design.clone();
            for i in 0..=n {
                let d = direction * i as f64 * TRAVEL_STEP_M;
                let s =
                    solve(m, &problem(z0 + d), &start).map_err(|source| plant_error(m, PlantProblem::Travel { travel_m: d, source }))?;
                let slot = (n as isize + (direction * i as f64) as isize) as usize;
                force_on_wheel[slot] = *s.multipliers.last().expect("the extra row");
                damper_length[slot] = (m.point(&s.configuration, &ends[1]) - m.point(&s.configuration, &ends[0])).norm();
                spring_length[slot] = (m.point(&s.configuration, &spring_ends[1]) - m.point(&s.configuration, &spring_ends[0])).norm();
                start = s.configuration;
            }
        }
        // the multiplier's sign follows the row's convention: W grows with bump
        let sign = if force_on_wheel[count - 1] > force_on_wheel[0] { 1.0 } else { -1.0 };
        let spring_length_m = Curve::new(-TRAVEL_RANGE_M, TRAVEL_STEP_M, spring_length);
        // the spring's share by virtual work, W_s = k (L0 - L_s) (-L_s'); the rest is the
        // bushings' (zero without bushings)
        let bushing: Vec<f64> = (0..count)
            .map(|i| {
                let d = -TRAVEL_RANGE_M + i as f64 * TRAVEL_STEP_M;
                let (l, slope) = spring_length_m.eval(d);
                sign * force_on_wheel[i] - k_file * (l0_file - l) * (-slope)
            })
            .collect();
        let bushing_force_n = Curve::new(-TRAVEL_RANGE_M, TRAVEL_STEP_M, bushing);
        let damper_length_m = Curve::new(-TRAVEL_RANGE_M, TRAVEL_STEP_M, damper_length);
        let g = m.gravity_mps2.norm();
        let eq = equilibrium(m, 0.0).map_err(|e| plant_error(m, e))?;
        let body_point = m
            .sensors
            .iter()
            .find(|(name, _)| name == "body")
            .map(|(_, a)| *a)
            .ok_or_else(|| plant_error(m, PlantProblem::NoSensor("body")))?;
        let gap = |c: &roadrec_multibody::Configuration| m.point(c, &wheel).z - m.point(c, &body_point).z;
        let equilibrium_travel_m = gap(&eq.configuration) - gap(&design);
        let mut corner = ReducedCorner {
            name: format!("reduced:{}", m.name),
            sprung_mass_kg: 0.0,
            unsprung_mass_kg: 0.0,
            spring_length_m,
            bushing_force_n,
            load_offset_kg: 0.0,
            spring_stiffness_n_per_m: k_file,
            spring_free_length_m: l0_file,
            damper_force_scale: 1.0,
            bushing_stiffness_scale: 1.0,
            damper_length_m,
            damper_velocity_mps: velocity,
            damper_force_n: force,
            equilibrium_travel_m,
            tire_stiffness_n_per_m: tire.stiffness_n_per_m,
            tire_damping_ns_per_m: tire.damping_ns_per_m,
            lift_off: tire.lift_off,
            gravity_mps2: m.gravity_mps2.norm(),
            full_frequencies_hz: [0.0; 2],
            damper_segment: Segment::default(),
        };
        let (load, rate) = corner.wheel_force(equilibrium_travel_m);
        if !(load > 0.0 && rate > 0.0) {
            return Err(plant_error(m, PlantProblem::NotSprung { load_n: load, rate_n_per_m: rate }));
        }
        let sprung_mass_kg = load / g;
        let full = roadrec_linear::modal::modes(&mechanism_state_space(m)?.a).map_err(|e| plant_error(m, e))?;
        let oscillatory: Vec<f64> = full.iter().filter(|x| x.damping_ratio < 1.0).map(|x| x.frequency_hz).collect();
        if oscillatory.len() < 2 {
            return Err(plant_error(m, PlantProblem::FewModes));
        }
        let (body_hz, wheel_hz) = (oscillatory[0], oscillatory[1]);
        let kt = tire.stiffness_n_per_m;
        // the undamped two-mass frequencies: det(K - w^2 M) = 0 with M = diag(ms, mu),
        // K = [[ks, -ks], [-ks, ks + kt]]
        let wheel_hop = |mu: f64| {
            let (a, b, c) = (sprung_mass_kg * mu, -(rate * mu + (rate + kt) * sprung_mass_kg), rate * kt);
            ((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)).sqrt() / (2.0 * std::f64::consts::PI)
        };
        // the wheel-hop frequency falls as mu grows: bisection on a log scale
        let target = wheel_hz;
        let (mut lo, mut hi) = (1e-3 * sprung_mass_kg, sprung_mass_kg);
        if !(wheel_hop(lo) > target && wheel_hop(hi) < target) {
            return Err(plant_error(m, PlantProblem::WheelHop { frequency_hz: target }));
        }
        for _ in 0..200 {
            let mid = (lo * hi).sqrt();
            if wheel_hop(mid) > target { lo = mid } else { hi = mid }
        }
        corner.sprung_mass_kg = sprung_mass_kg;
        corner.load_offset_kg = sprung_mass_kg - m.groups[body_group].mass_kg;
        corner.unsprung_mass_kg = (lo * hi).sqrt();
        corner.full_frequencies_hz = [body_hz, wheel_hz];
        Ok(corner)
    }

    /// The suspension's force on the wheel `W(d)`, N, and the wheel rate `W'(d)`, N/m:
    /// `k (L0 - L_s(d)) (-L_s'(d)) + s_b W_b(d)`.
    pub fn wheel_force(&self, d: f64) -> (f64, f64) {
        let h = 1e-6;
        (self.wheel_force_n(d), (self.wheel_force_n(d + h) - self.wheel_force_n(d - h)) / (2.0 * h))
    }

    /// `W(d)` alone (what the equations of motion need; its rate is three times the work).
    fn wheel_force_n(&self, d: f64) -> f64 {
        self.travel_terms(d).0
    }

    /// `W(d)` and the damper's motion ratio `L'(d)`: the three curves located once on their
    /// common grid (the derivation tabulates them on one; each apart otherwise).
    fn travel_terms(&self, d: f64) -> (f64, f64) {
        let knot = self.spring_length_m.locate(d);
        let on_grid = |c: &Curve| if self.spring_length_m.same_grid(c) { c.at(&knot) } else { c.eval(d) };
        let (l, slope) = self.spring_length_m.at(&knot);
        let wheel = self.spring_stiffness_n_per_m * (self.spring_free_length_m - l) * (-slope)
            + self.bushing_stiffness_scale * on_grid(&self.bushing_force_n).0;
        (wheel, on_grid(&self.damper_length_m).1)
    }

    /// The multibody `--params` values of this corner (the scales relative to its file).
    pub fn values(&self) -> Vec<(String, f64)> {
        vec![
            ("sprung_mass_kg".into(), self.sprung_mass_kg - self.load_offset_kg),
            ("spring_stiffness_n_per_m".into(), self.spring_stiffness_n_per_m),
            ("spring_free_length_m".into(), self.spring_free_length_m),
            ("damper_force_scale".into(), self.damper_force_scale),
            ("tire_stiffness_n_per_m".into(), self.tire_stiffness_n_per_m),
            ("bushing_stiffness_scale".into(), self.bushing_stiffness_scale),
        ]
    }

    /// This corner with multibody `--params` applied (keys of
    /// [`roadrec_multibody::params::KEYS`]); as there, a new mass, spring rate or bushing scale
    /// without `spring_free_length_m` keeps the equilibrium travel: `W(d_eq) = m_s g` solved for
    /// the free length. The effective unsprung mass (the linkage's inertia at the wheel) stays.
    ///
    /// # Errors
    /// An unknown key or a non-positive value.
    pub fn with_params(&self, params: &[(String, f64)]) -> Result<ReducedCorner, CouplingError> {
        let mut out = self.clone();
        let (mut free_length, mut keeps_height) = (None, false);
        for (key, v) in params {
            if !(v.is_finite() && *v > 0.0) {
                return Err(CouplingError::ParamValue { key: key.clone(), value: *v });
            }
            match key.as_str() {
                "sprung_mass_kg" => (out.sprung_mass_kg, keeps_height) = (*v + self.load_offset_kg, true),
                "spring_stiffness_n_per_m" => (out.spring_stiffness_n_per_m, keeps_height) = (*v, true),
                "spring_free_length_m" => free_length = Some(*v),
                "damper_force_scale" => out.damper_force_scale = *v,
                "tire_stiffness_n_per_m" => out.tire_stiffness_n_per_m = *v,
                "bushing_stiffness_scale" => (out.bushing_stiffness_scale, keeps_height) = (*v, true),
                other => {
                    return Err(CouplingError::ParamKey {
                        key: other.to_string(),
                        model: self.name.clone(),
                        known: roadrec_multibody::params::KEYS.join(", "),
                    });
                }
            }
        }
        if let Some(l0) = free_length {
            out.spring_free_length_m = l0;
        } else if keeps_height {
            let d = out.equilibrium_travel_m;
            let (l, slope) = out.spring_length_m.eval(d);
            let rest = out.sprung_mass_kg * out.gravity_mps2 - out.bushing_stiffness_scale * out.bushing_force_n.eval(d).0;
            out.spring_free_length_m = l + rest / (out.spring_stiffness_n_per_m * -slope);
        }
        Ok(out)
    }

    /// The static tire deflection, m.
    fn tire_deflection_m(&self) -> f64 {
        (self.sprung_mass_kg + self.unsprung_mass_kg) * self.gravity_mps2 / self.tire_stiffness_n_per_m
    }

    /// Body and wheel accelerations at state `[z_b, z_w, z_b', z_w']` and road height `road_m`.
    pub fn accelerations(&self, x: &[f64], road_m: f64) -> [f64; 2] {
        let mut segment = self.damper_segment.0;
        self.accelerations_from(x, road_m, &mut segment)
    }

    /// [`ReducedCorner::accelerations`], the damper table searched from `segment` (updated).
    fn accelerations_from(&self, x: &[f64], road_m: f64, segment: &mut usize) -> [f64; 2] {
        let d = self.equilibrium_travel_m + x[1] - x[0];
        let rate = x[3] - x[2];
        let (w, ratio) = self.travel_terms(d);
        let table = roadrec_multibody::forces::table_force_from(&self.damper_velocity_mps, &self.damper_force_n, ratio * rate, segment);
        let tension = self.damper_force_scale * table;
        // generalised force of the suspension on the travel coordinate, N
        let suspension = -w - tension * ratio;
        let mut tire = self.tire_stiffness_n_per_m * (self.tire_deflection_m() + road_m - x[1]) - self.tire_damping_ns_per_m * x[3];
        if self.lift_off {
            tire = tire.max(0.0);
        }
        let g = self.gravity_mps2;
        [-suspension / self.sprung_mass_kg - g, (suspension + tire) / self.unsprung_mass_kg - g]
    }

    /// The kinematic curves over `travels_m`: wheel force (N), wheel rate (N/m), damper motion
    /// ratio, for the comparison with the full corner.
    pub fn curves(&self, travels_m: &[f64]) -> Vec<[f64; 4]> {
        travels_m
            .iter()
            .map(|&d| {
                let (w, k) = self.wheel_force(d);
                [d, w, k, self.damper_length_m.eval(d).1]
            })
            .collect()
    }
}

impl Plant for ReducedCorner {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn states(&self) -> usize {
        4
    }
    fn inputs(&self) -> usize {
        1
    }
    fn sensor_names(&self) -> Vec<String> {
        vec!["body_acc_mps2".into(), "wheel_acc_mps2".into()]
    }
    fn sensors(&self) -> usize {
        2
    }
    fn state_names(&self) -> Vec<String> {
        ["body_z_m", "wheel_z_m", "body_z_rate_mps", "wheel_z_rate_mps"].map(String::from).to_vec()
    }
    fn equilibrium(&self, road_m: &[f64]) -> Result<Vec<f64>, CouplingError> {
        Ok(vec![road_m[0], road_m[0], 0.0, 0.0])
    }
    fn evaluate(&mut self, x: &[f64], road_m: &[f64], dx: &mut [f64], acc_mps2: &mut [f64]) -> f64 {
        let mut segment = self.damper_segment.0;
        let a = self.accelerations_from(x, road_m[0], &mut segment);
        self.damper_segment.0 = segment;
        dx[0] = x[2];
        dx[1] = x[3];
        dx[2] = a[0];
        dx[3] = a[1];
        acc_mps2[0] = a[0];
        acc_mps2[1] = a[1];
        0.0
    }
    fn velocity_states(&self) -> Range<usize> {
        2..4
    }
    /// Central differences of [`ReducedCorner::accelerations`] at equilibrium (steps 1e-7 m,
    /// 1e-7 m/s; the curves are C1 and the damper table piecewise linear, as the full corner's
    /// linearisation sees it).
    fn linearised(&self) -> Result<StateSpace, CouplingError> {
        let h = 1e-7;
        let x0 = [0.0; 4];
        let mut jac = DMatrix::zeros(2, 5);
        for j in 0..5 {
            let (mut up, mut down) = (x0, x0);
            let (mut r_up, mut r_down) = (0.0, 0.0);
            if j < 4 {
                up[j] += h;
                down[j] -= h;
            } else {
                r_up = h;
                r_down = -h;
            }
            let (a, b) = (self.accelerations(&up, r_up), self.accelerations(&down, r_down));
            for i in 0..2 {
                jac[(i, j)] = (a[i] - b[i]) / (2.0 * h);
            }
        }
        let mut a = DMatrix::zeros(4, 4);
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        a.view_mut((2, 0), (2, 4)).copy_from(&jac.view((0, 0), (2, 4)));
        let mut b = DMatrix::zeros(4, 1);
        b.view_mut((2, 0), (2, 1)).copy_from(&jac.view((0, 4), (2, 1)));
        Ok(StateSpace { a, b, c: jac.view((0, 0), (2, 4)).into_owned(), d: jac.view((0, 4), (2, 1)).into_owned() })
    }
}

/// Output-error residuals of a reduced corner's multibody `--params` for
/// [`roadrec_linear::identify::fit`]: `theta = (ln p_free, bias...)`, the corner driven from
/// equilibrium on the first road sample over `road_m` (the integrator at `config`), the
/// Jacobian by forward differences of `ln p` ([`FD_STEP`]; the integration error, at
/// `config.rtol`, stays well below the step's effect).
pub struct ReducedFit<'a> {
    /// The corner at its file's values.
    pub base: &'a ReducedCorner,
    /// The parameter keys ([`ReducedCorner::values`] order).
    pub keys: Vec<String>,
    /// Every key's value at the start (and of the held ones).
    pub start: Vec<f64>,
    /// Free key indices.
    pub free: Vec<usize>,
    /// Road heights per sample, m.
    pub road_m: &'a [f64],
    /// Measured accelerations, row-major `samples x outputs.len()`.
    pub measured: &'a [f64],
    /// The sensors measured (0 body, 1 wheel), in the column order of `measured`.
    pub outputs: Vec<usize>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Integrator settings.
    pub config: crate::integrate::SolverConfig,
}

/// Relative step of [`ReducedFit`]'s finite differences: the integrator's error (rtol 1e-8,
/// adaptive steps that differ between neighbouring parameters) is noise of about 1e-6 m/s^2 in
/// the wheel's acceleration, which a 1e-5 step turned into Jacobian errors of order one (the
/// fit stopped 25 % off); at 1e-3 the noise is 1e-3 of the difference, the truncation 5e-4.
pub const FD_STEP: f64 = 1e-3;

impl ReducedFit<'_> {
    /// The corner at `theta`'s parameters.
    ///
    /// # Errors
    /// Values the corner refuses.
    pub fn corner(&self, theta: &[f64]) -> Result<ReducedCorner, CouplingError> {
        let pairs: Vec<(String, f64)> = self.free.iter().enumerate().map(|(i, &j)| (self.keys[j].clone(), theta[i].exp())).collect();
        let held: Vec<(String, f64)> = (0..self.keys.len())
            .filter(|j| !self.free.contains(j) && self.keys[*j] != "spring_free_length_m")
            .map(|j| (self.keys[j].clone(), self.start[j]))
            .collect();
        self.base.with_params(&[held, pairs].concat())
    }

    fn outputs_at(&self, theta: &[f64]) -> Result<Vec<f64>, roadrec_linear::LinearError> {
        let fail = |e: CouplingError| roadrec_linear::LinearError::Simulation(Box::new(e));
        let mut corner = self.corner(theta).map_err(fail)?;
        let run = crate::cosim::simulate(&mut corner, self.road_m, self.rate_hz, &self.config, &mut |_| {}).map_err(fail)?;
        let names: Vec<String> = {
            let sensors = corner.sensor_names();
            self.outputs.iter().map(|&i| sensors[i].clone()).collect()
        };
        run.interleaved(&names).map_err(|e| fail(e.into()))
    }
}

impl roadrec_linear::identify::Residuals for ReducedFit<'_> {
    fn evaluate(&self, theta: &[f64]) -> Result<roadrec_linear::identify::Evaluation, roadrec_linear::LinearError> {
        let l = self.outputs.len();
        let p = self.free.len();
        let base = self.outputs_at(theta)?;
        let rows = base.len();
        if rows != self.measured.len() {
            return Err(roadrec_linear::LinearError::Samples {
                inputs_found: rows,
                inputs: l,
                measured_found: self.measured.len(),
                channels: l,
            });
        }
        let bias = &theta[p..p + l];
        let fitted: Vec<f64> = base.iter().enumerate().map(|(r, y)| y + bias[r % l]).collect();
        let residual: Vec<f64> = fitted.iter().zip(self.measured).map(|(f, m)| f - m).collect();
        let mut jacobian = DMatrix::zeros(rows, p + l);
        for j in 0..p {
            let mut up = theta.to_vec();
            up[j] += FD_STEP;
            let shifted = self.outputs_at(&up)?;
            for r in 0..rows {
                jacobian[(r, j)] = (shifted[r] - base[r]) / FD_STEP;
            }
        }
        for r in 0..rows {
            jacobian[(r, p + r % l)] = 1.0;
        }
        Ok(roadrec_linear::identify::Evaluation { residual, jacobian, fitted })
    }
}

#[cfg(test)]
mod params_tests {
    use super::*;

    /// The reduced corner parametrised by the multibody keys equals the one derived from the
    /// mechanism with those keys applied: accelerations at states across +-50 mm of travel
    /// and +-1 m/s of rate agree to 0.5 % of their scale (the bushings' share is scaled, not
    /// re-solved, and the linkage settles slightly differently under a new preload).
    #[test]
    fn with_params_matches_the_rederived_corner() {
        let (text, path) = roadrec_multibody::models::builtin("macpherson").unwrap();
        let m = Mechanism::assemble(&roadrec_multibody::parse(text, path).unwrap()).unwrap();
        let base = ReducedCorner::derive(&m).unwrap();
        let params: Vec<(String, f64)> = [
            ("spring_stiffness_n_per_m", 14000.0),
            ("damper_force_scale", 1.3),
            ("tire_stiffness_n_per_m", 180000.0),
            ("sprung_mass_kg", 480.0),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
        let a = base.with_params(&params).unwrap();
        let b = ReducedCorner::derive(&roadrec_multibody::params::apply(&m, &params).unwrap()).unwrap();
        eprintln!(
            "with_params: ms {} mu {} l0 {} d_eq {}",
            a.sprung_mass_kg, a.unsprung_mass_kg, a.spring_free_length_m, a.equilibrium_travel_m
        );
        eprintln!(
            "rederived:   ms {} mu {} l0 {} d_eq {}",
            b.sprung_mass_kg, b.unsprung_mass_kg, b.spring_free_length_m, b.equilibrium_travel_m
        );
        let mut worst = [0.0f64; 2];
        for dz in [-0.05, -0.02, 0.0, 0.02, 0.05] {
            for v in [-1.0, 0.0, 1.0] {
                let x = [0.0, dz, 0.0, v];
                let (ya, yb) = (a.accelerations(&x, 0.0), b.accelerations(&x, 0.0));
                for i in 0..2 {
                    worst[i] = worst[i].max((ya[i] - yb[i]).abs());
                }
            }
        }
        eprintln!("worst difference {worst:?} m/s^2");
        // body to 1e-3 m/s^2; wheel to 1 m/s^2 of accelerations up to 160 m/s^2 (the effective
        // unsprung mass, matched on the wheel-hop frequency, moves 0.3 % with the tire)
        assert!(worst[0] < 1e-3 && worst[1] < 1.0, "{worst:?}");
    }
}

#[cfg(test)]
mod tests;
