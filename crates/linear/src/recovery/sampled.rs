//! The sampled recovery ([`SampledLinearRecovery`]): the road held linearly between samples and
//! each road sample solved from that sample's accelerations, in the controller's high-gain
//! limit.

use super::*;

/// [`SampledLinearRecovery`] sample by sample ([`SampledLinearRecovery::stepper`]).
pub struct SampledStepper<'a> {
    recovery: &'a SampledLinearRecovery,
    x: DVector<f64>,
    free: DVector<f64>,
    u: DVector<f64>,
    r: DVector<f64>,
    started: bool,
}

impl RecoveryStepper for SampledStepper<'_> {
    fn step(&mut self, accelerations: &[f64]) -> &[f64] {
        let s = self.recovery;
        if self.started {
            // the state the interval reaches without the new sample's share
            self.free.gemv(1.0, &s.plant.phi, &self.x, 0.0);
            self.free.gemv(1.0, &s.plant.gamma_now, &self.u, 1.0);
            self.r.copy_from_slice(accelerations);
            self.u.gemv(1.0, &s.h, &self.r, 0.0);
            self.u.gemv(-1.0, &s.hc, &self.free, 1.0);
            // factorised and checked non-singular in `new`
            s.solve.solve_mut(&mut self.u);
            self.x.copy_from(&self.free);
            self.x.gemv(1.0, &s.plant.gamma_next, &self.u, 1.0);
        }
        self.started = true;
        self.u.as_slice()
    }
}

/// The sampled recovery: the road held linearly between samples, as [`simulate`] drives the
/// model, and each road sample solved so that the controller's high-gain limit
/// `0 = -G u_k + H (r_k - y_k)` holds at the sample itself (the linear, exactly discretised
/// counterpart of `roadrec_coupling`'s sampled formulation). With the plant's first-order-hold
/// discretisation `x_{k+1} = Phi x_k + Gn u_k + Gx u_{k+1}` and `y = C x + D u`,
/// `(G I + H (D + C Gx)) u_{k+1} = H (r_{k+1} - C (Phi x_k + Gn u_k))`: one small solve per
/// sample with a matrix factorised once. Accelerations that really come from a linearly held
/// road return it to rounding (plus the `G` term's slow pull); the accelerations are never
/// interpolated between samples.
#[derive(Debug, Clone)]
pub struct SampledLinearRecovery {
    plant: Discrete,
    /// `H C`, `H` (roads x sensors).
    hc: DMatrix<f64>,
    h: DMatrix<f64>,
    /// LU of `G I + H (D + C Gx)`.
    solve: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    sensors: usize,
    /// The recursion on `s_k = [x_k; u_k]`: `s_{k+1} = recursion s_k + input r_{k+1}`.
    recursion: DMatrix<f64>,
    input: DMatrix<f64>,
}

impl SampledLinearRecovery {
    /// Discretises the plant and checks that the per-sample recursion is stable.
    ///
    /// # Errors
    /// `H` of the wrong shape, a non-positive rate, a singular per-sample matrix (the roads do
    /// not act on the H-weighted accelerations), a recursion with an eigenvalue outside the unit
    /// circle (beyond the drift pair's rounding, 1e-9).
    pub fn new(model: &StateSpace, gains: &Gains, rate_hz: f64) -> Result<Self, LinearError> {
        check_positive("rate_hz", rate_hz)?;
        let (n, m, l) = (model.states(), model.inputs(), model.outputs());
        let h = &gains.h_per_s;
        if h.nrows() != m || h.ncols() != l {
            return Err(LinearError::GainShape { rows: h.nrows(), cols: h.ncols(), roads: m, sensors: l });
        }
        let plant = discretize(&model.a, &model.b, 1.0 / rate_hz, Hold::Linear);
        let direct = DMatrix::identity(m, m) * gains.g_per_s + h * (&model.d + &model.c * &plant.gamma_next);
        let solve = direct.clone().lu();
        let k = solve
            .solve(h)
            .ok_or(LinearError::Singular("G I + H (D + C Gx): the roads do not act on the H-weighted accelerations at the samples"))?;
        // the recursion on [x; u]: x' = Phi x + Gn u + Gx u', u' = K (r' - C (Phi x + Gn u))
        let kc = &k * &model.c;
        let mut a = DMatrix::zeros(n + m, n + m);
        let (phi, gn, gx) = (&plant.phi, &plant.gamma_now, &plant.gamma_next);
        a.view_mut((0, 0), (n, n)).copy_from(&(phi - gx * &kc * phi));
        a.view_mut((0, n), (n, m)).copy_from(&(gn - gx * &kc * gn));
        a.view_mut((n, 0), (m, n)).copy_from(&(-(&kc * phi)));
        a.view_mut((n, n), (m, m)).copy_from(&(-(&kc * gn)));
        let radius = nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, crate::modal::MAX_ITERATIONS)
            .map_or(f64::NAN, |schur| schur.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max));
        if !(radius <= 1.0 + 1e-9) {
            return Err(LinearError::InvalidParameter {
                name: "sampled recursion spectral radius".into(),
                value: radius,
                expected: "at most 1: these gains make the per-sample recovery unstable at this rate",
            });
        }
        let mut input = DMatrix::zeros(n + m, l);
        input.view_mut((0, 0), (n, l)).copy_from(&(gx * &k));
        input.view_mut((n, 0), (m, l)).copy_from(&k);
        Ok(SampledLinearRecovery { plant, hc: h * &model.c, h: h.clone(), solve, sensors: l, recursion: a, input })
    }

    /// The recursion as a discrete system on `s_k = [x_k; u_k]` (model state, road):
    /// `s_{k+1} = A s_k + B r_{k+1}`, returned as `(A, B)`.
    pub fn recursion(&self) -> (&DMatrix<f64>, &DMatrix<f64>) {
        (&self.recursion, &self.input)
    }

    /// Recovers the roads from accelerations given row-major (`samples x sensors`), writing
    /// `samples x roads` row-major into `roads_out` (resized). Starts from rest on a road at 0.
    ///
    /// # Errors
    /// A sensor count that does not match.
    pub fn recover_into(&self, accelerations: &[f64], sensors: usize, roads_out: &mut Vec<f64>) -> Result<(), LinearError> {
        if sensors != self.sensors || !accelerations.len().is_multiple_of(sensors) {
            return Err(LinearError::Count {
                what: "acceleration channels",
                found: sensors,
                expected: format!("has {} sensors", self.sensors),
            });
        }
        let samples = accelerations.len() / sensors;
        roads_out.clear();
        let mut stepper = self.stepper();
        for k in 0..samples {
            roads_out.extend_from_slice(stepper.step(&accelerations[k * sensors..(k + 1) * sensors]));
        }
        Ok(())
    }

    /// The recovery sample by sample, from rest on a road at 0 as
    /// [`SampledLinearRecovery::recover_into`].
    pub fn stepper(&self) -> SampledStepper<'_> {
        let (n, m) = (self.plant.phi.nrows(), self.h.nrows());
        SampledStepper {
            recovery: self,
            x: DVector::zeros(n),
            free: DVector::zeros(n),
            u: DVector::zeros(m),
            r: DVector::zeros(self.sensors),
            started: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{FullCarParams, HalfCarPitchParams, QuarterCarParams};

    /// The sampled recovery inverts `simulate` to rounding: quarter, half (pitch) and full car on
    /// a rough two-frequency road, every road back to 1e-9 m (rounding and the G term's slow
    /// pull, G/H ~ 2e-7 1/s^2 on centimetres over 8 s: below 1e-9 m), where the ODE recovery
    /// of the same data, which interpolates the accelerations between samples, is off by
    /// micrometres.
    #[test]
    fn sampled_recovery_inverts_the_linear_hold_simulation() {
        let models = [
            QuarterCarParams::default().model().unwrap(),
            HalfCarPitchParams::default().model().unwrap(),
            FullCarParams::default().model().unwrap(),
        ];
        for model in &models {
            let ss = model.state_space();
            let (m, l) = (ss.inputs(), ss.outputs());
            let samples = 4096;
            let road: Vec<f64> = (0..samples * m)
                .map(|i| {
                    let (k, j) = ((i / m) as f64, (i % m) as f64);
                    0.01 * (k * (0.011 + 0.002 * j)).sin() * (k * 0.0007).sin() + 0.002 * (k * (0.31 + 0.05 * j)).sin() * (k * 0.001).sin()
                })
                .collect();
            let sim = simulate(&ss, &road, m, 512.0, Hold::Linear).unwrap();
            let gains = Gains::per_corner(model, 2.0, THESIS_H_PER_S);
            let sampled = SampledLinearRecovery::new(&ss, &gains, 512.0).unwrap();
            let mut out = Vec::new();
            sampled.recover_into(&sim.outputs, l, &mut out).unwrap();
            let error = out.iter().zip(&road).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let ode = LinearRecovery::new(&ss, &gains, 512.0, Hold::Linear).unwrap();
            let mut out_ode = Vec::new();
            ode.recover_into(&sim.outputs, l, &mut out_ode).unwrap();
            let error_ode = out_ode.iter().zip(&road).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(error < 1e-9, "{}: sampled max error {error:e} m", model.name);
            assert!(error_ode > 100.0 * error, "{}: ODE {error_ode:e} m, sampled {error:e} m", model.name);
            // sample by sample, as a stream is recovered: exactly the batch's roads
            let mut streamed = sampled.stepper();
            let mut streamed_ode = ode.stepper();
            for k in 0..samples {
                let r = &sim.outputs[k * l..(k + 1) * l];
                assert_eq!(streamed.step(r), &out[k * m..(k + 1) * m], "{}: sampled stepper at {k}", model.name);
                assert_eq!(streamed_ode.step(r), &out_ode[k * m..(k + 1) * m], "{}: ode stepper at {k}", model.name);
            }
        }
    }

    /// A sampled recovery with gains whose high-gain limit does not act on the roads is refused.
    #[test]
    fn sampled_recovery_refuses_roads_it_cannot_see() {
        let ss = QuarterCarParams::default().model().unwrap().state_space();
        // H weighs body and wheel so that H (D + C Gx) cancels G: a singular per-sample matrix
        let gx = discretize(&ss.a, &ss.b, 1.0 / 512.0, Hold::Linear).gamma_next;
        let p = &ss.d + &ss.c * &gx;
        let gains = Gains { g_per_s: 0.0, h_per_s: DMatrix::from_row_slice(1, 2, &[p[(1, 0)], -p[(0, 0)]]) };
        let err = SampledLinearRecovery::new(&ss, &gains, 512.0).unwrap_err();
        assert!(matches!(err, LinearError::Singular(_)), "{err}");
    }
}
