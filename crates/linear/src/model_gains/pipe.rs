//! The recovery pipeline (road process, plant, recovery, noise) as one linear system, and the
//! mean-square error it predicts over a record.

use super::*;

/// The pipeline as one linear system on `z = [roads (ROAD_STATES each), plant state, recovery
/// state, previous noise (sensors)]`: `z_{k+1} = F z_k + (innovations)`, from a start
/// covariance `P_0` (the road's stationary statistics), the error `e = u - (w - w0)` a state.
pub(super) struct Pipe {
    pub(super) f: DMatrix<f64>,
    pub(super) road_q: DMatrix<f64>,
    pub(super) start: DMatrix<f64>,
    pub(super) noise_in: DMatrix<f64>,
    pub(super) error: DMatrix<f64>,
    pub(super) relative_road: DMatrix<f64>,
}

impl Pipe {
    pub(super) fn new(plant: &StateSpace, gains: &Gains, config: &ModelGainsConfig) -> Option<Pipe> {
        let (n, m, l) = (plant.states(), plant.inputs(), plant.outputs());
        let dt = 1.0 / config.rate_hz;
        let p = discretize(&plant.a, &plant.b, dt, Hold::Linear);
        let (cp, dp) = (&plant.c, &plant.d);
        let nr = n + m;
        let nw = ROAD_STATES * m;
        let size = nw + n + nr + l;
        let (ip, ir, inn) = (nw, nw + n, nw + n + nr);
        // the road block: its transition, innovation covariance and start covariance
        let (phi_w, q_w, stationary) = road_process(config);
        let mut f_road = DMatrix::zeros(nw, nw);
        let mut road_q = DMatrix::zeros(size, size);
        let mut start = DMatrix::zeros(size, size);
        // the plant's input, the height relative to the first sample: rho = L z_road
        let mut relative = DMatrix::zeros(m, nw);
        for i in 0..m {
            let o = ROAD_STATES * i;
            f_road.view_mut((o, o), (3, 3)).copy_from(&phi_w);
            f_road[(o + 3, o + 3)] = 1.0;
            road_q.view_mut((o, o), (3, 3)).copy_from(&q_w);
            start.view_mut((o, o), (3, 3)).copy_from(&stationary);
            // w0 is w at the first sample
            for k in 0..3 {
                start[(o + k, o + 3)] = stationary[(k, 0)];
                start[(o + 3, o + k)] = stationary[(0, k)];
            }
            start[(o + 3, o + 3)] = stationary[(0, 0)];
            relative[(i, o)] = 1.0;
            relative[(i, o + 3)] = -1.0;
        }
        // rho_{k+1} = L F_road z_road (+ innovation, through the road rows of the state)
        let rho_next = &relative * &f_road;
        let y_next_xp = cp * &p.phi;
        let y_next_road = cp * (&p.gamma_now * &relative + &p.gamma_next * &rho_next) + dp * &rho_next;
        let mut f = DMatrix::zeros(size, size);
        f.view_mut((0, 0), (nw, nw)).copy_from(&f_road);
        f.view_mut((ip, ip), (n, n)).copy_from(&p.phi);
        f.view_mut((ip, 0), (n, nw)).copy_from(&(&p.gamma_now * &relative + &p.gamma_next * &rho_next));
        // the recovery: s' = A s + B0 r + B1 r', r = y + noise
        let (a, b_now, b_next) = match config.pipeline {
            Pipeline::LinearHold => {
                let d = LinearRecovery::new(plant, gains, config.rate_hz, Hold::Linear).ok()?.discrete;
                (d.phi, d.gamma_now, d.gamma_next)
            }
            Pipeline::Sampled => {
                let s = SampledLinearRecovery::new(plant, gains, config.rate_hz).ok()?;
                let (a, b) = s.recursion();
                (a.clone(), DMatrix::zeros(b.nrows(), b.ncols()), b.clone())
            }
        };
        f.view_mut((ir, ir), (nr, nr)).copy_from(&a);
        f.view_mut((ir, ip), (nr, n)).copy_from(&(&b_now * cp + &b_next * &y_next_xp));
        f.view_mut((ir, 0), (nr, nw)).copy_from(&(&b_now * dp * &relative + &b_next * &y_next_road));
        f.view_mut((ir, inn), (nr, l)).copy_from(&b_now);
        let mut noise_in = DMatrix::zeros(size, l);
        noise_in.view_mut((ir, 0), (nr, l)).copy_from(&b_next);
        noise_in.view_mut((inn, 0), (l, l)).fill_with_identity();
        // The road's innovation reaches the plant and the recovery within the step (through
        // the new sample): with the innovation as part of z_{k+1}, `z_{k+1} = F z_k + J omega`,
        // J maps the road rows' innovation into the plant and recovery rows.
        let mut through = DMatrix::zeros(size, nw);
        through.view_mut((0, 0), (nw, nw)).fill_with_identity();
        through.view_mut((ip, 0), (n, nw)).copy_from(&(&p.gamma_next * &relative));
        let y_next_innovation = (cp * &p.gamma_next + dp) * &relative;
        through.view_mut((ir, 0), (nr, nw)).copy_from(&(&b_next * &y_next_innovation));
        let road_q = &through * road_q.view((0, 0), (nw, nw)) * through.transpose();
        // Difference coordinates: the recovery state minus what it recovers in the twin world,
        // `d = [x_model - x_plant; u - rho]`, so the error is a state and its covariance is not
        // the small difference of two large ones (a road of 0.1 m RMS, an error 1e-6 of it).
        // `z' = T z`, `T = I - embed`, `T^-1 = I + embed`.
        let mut embed = DMatrix::zeros(size, size);
        for i in 0..n {
            embed[(ir + i, ip + i)] = 1.0;
        }
        embed.view_mut((ir + n, 0), (m, nw)).copy_from(&relative);
        let identity = DMatrix::<f64>::identity(size, size);
        let (to, from) = (&identity - &embed, &identity + &embed);
        let f = &to * f * &from;
        let road_q = &to * road_q * to.transpose();
        let start = &to * start * to.transpose();
        let noise_in = &to * noise_in;
        let mut error = DMatrix::zeros(m, size);
        for i in 0..m {
            error[(i, ir + n + i)] = 1.0;
        }
        let mut relative_road = DMatrix::zeros(m, size);
        relative_road.view_mut((0, 0), (m, nw)).copy_from(&relative);
        let pipe = Pipe { f, road_q, start, noise_in, error, relative_road };
        match config.highpass {
            None => Some(pipe),
            Some((order, cutoff_hz)) => {
                let sos =
                    roadrec_signal::butterworth::digital(order, cutoff_hz, config.rate_hz, roadrec_signal::butterworth::Pass::High).ok()?;
                Some(pipe.filtered(&sos))
            }
        }
    }

    /// The pipeline with the error and the relative road passed through `sos` twice (each
    /// section in transposed direct form II: `y = s1 + b0 x`, `s1' = -a1 s1 + s2 + (b1 - a1
    /// b0) x`, `s2' = -a2 s1 + (b2 - a2 b0) x`), appended as states per signal.
    pub(super) fn filtered(self, sos: &roadrec_signal::butterworth::Sos) -> Pipe {
        let sections: Vec<_> = sos.sections.iter().chain(&sos.sections).copied().collect();
        let k = 2 * sections.len();
        // one cascade as (A, B, C, D) of order k
        let mut a = DMatrix::zeros(k, k);
        let mut b = DMatrix::zeros(k, 1);
        let mut c = DMatrix::zeros(1, k);
        let mut d = 1.0;
        for (i, sec) in sections.iter().enumerate() {
            // this section's input is the cascade so far: c x + d u
            let o = 2 * i;
            let (b0, b1, b2) = (sec.b[0], sec.b[1], sec.b[2]);
            let (a1, a2) = (sec.a[0], sec.a[1]);
            let (g1, g2) = (b1 - a1 * b0, b2 - a2 * b0);
            for j in 0..o {
                a[(o, j)] = g1 * c[(0, j)];
                a[(o + 1, j)] = g2 * c[(0, j)];
            }
            a[(o, o)] = -a1;
            a[(o, o + 1)] = 1.0;
            a[(o + 1, o)] = -a2;
            b[(o, 0)] = g1 * d;
            b[(o + 1, 0)] = g2 * d;
            // output: s1 + b0 (c x + d u)
            let mut next = c.clone() * b0;
            next[(0, o)] += 1.0;
            c = next;
            d *= b0;
        }
        let size = self.f.nrows();
        let signals = [self.error.clone(), self.relative_road.clone()];
        let rows: usize = signals.iter().map(|s| s.nrows()).sum();
        let grown = size + k * rows;
        let mut f = DMatrix::zeros(grown, grown);
        f.view_mut((0, 0), (size, size)).copy_from(&self.f);
        let mut outputs = Vec::new();
        let mut at = size;
        for signal in &signals {
            let mut out = DMatrix::zeros(signal.nrows(), grown);
            for r in 0..signal.nrows() {
                let row = signal.row(r);
                f.view_mut((at, 0), (k, size)).copy_from(&(&b * row));
                f.view_mut((at, at), (k, k)).copy_from(&a);
                out.view_mut((r, 0), (1, size)).copy_from(&(row * d));
                out.view_mut((r, at), (1, k)).copy_from(&c);
                at += k;
            }
            outputs.push(out);
        }
        let pad = |m: &DMatrix<f64>| {
            let mut g = DMatrix::zeros(grown, grown);
            g.view_mut((0, 0), (size, size)).copy_from(m);
            g
        };
        let mut noise_in = DMatrix::zeros(grown, self.noise_in.ncols());
        noise_in.view_mut((0, 0), (size, self.noise_in.ncols())).copy_from(&self.noise_in);
        let relative_road = outputs.pop().unwrap_or_default();
        let error = outputs.pop().unwrap_or_default();
        Pipe { f, road_q: pad(&self.road_q), start: pad(&self.start), noise_in, error, relative_road }
    }

    /// Mean over `samples` and the roads of `E[(rows z)^2]` for innovations `q` per step and
    /// start covariance `start`: `S_N = sum_k F^k P_0 F^kT + sum_k P_k`.
    pub(super) fn mean_square(&self, rows: &DMatrix<f64>, q: &DMatrix<f64>, start: Option<&DMatrix<f64>>, samples: usize) -> f64 {
        let mut s = summed_covariance(&self.f, q, samples).1;
        if let Some(p0) = start {
            s += summed_covariance(&self.f, p0, samples).0;
        }
        (rows * s * rows.transpose()).trace() / (samples as f64 * rows.nrows() as f64)
    }
}
