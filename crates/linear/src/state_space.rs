//! State space of thesis eq. 4.4: `x = [q, q']`, `x' = A x + B w`, `y = C x + D w`.

use crate::VehicleModel;
use nalgebra::DMatrix;

/// A continuous linear time-invariant system.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix, n x n.
    pub a: DMatrix<f64>,
    /// Input matrix, n x m.
    pub b: DMatrix<f64>,
    /// Output matrix, l x n.
    pub c: DMatrix<f64>,
    /// Feed-through, l x m.
    pub d: DMatrix<f64>,
}

impl StateSpace {
    /// Eq. 4.4 with sensor outputs `y = S q'' = S (-M^-1 K q - M^-1 C q' + M^-1 F w)`.
    pub fn from_model(model: &VehicleModel) -> Self {
        let n = model.dof();
        // M is diagonal with positive entries (checked at assembly): invert it entrywise.
        let m_inv = DMatrix::from_diagonal(&model.m.diagonal().map(|v| 1.0 / v));
        let mk = -(&m_inv * &model.k);
        let mc = -(&m_inv * &model.c);
        let mf = &m_inv * &model.f;
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n)).copy_from(&mk);
        a.view_mut((n, n), (n, n)).copy_from(&mc);
        let mut b = DMatrix::zeros(2 * n, model.roads());
        b.view_mut((n, 0), (n, model.roads())).copy_from(&mf);
        let mut acceleration = DMatrix::zeros(n, 2 * n);
        acceleration.view_mut((0, 0), (n, n)).copy_from(&mk);
        acceleration.view_mut((0, n), (n, n)).copy_from(&mc);
        let c = &model.sensors * acceleration;
        let d = &model.sensors * mf;
        StateSpace { a, b, c, d }
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.c.nrows()
    }

    /// The same system observed through the outputs `rows` only (in that order): a sensor
    /// subset.
    ///
    /// # Panics
    /// Never for indices below [`StateSpace::outputs`]; callers check names first.
    pub fn select_outputs(&self, rows: &[usize]) -> StateSpace {
        StateSpace { a: self.a.clone(), b: self.b.clone(), c: self.c.select_rows(rows), d: self.d.select_rows(rows) }
    }

    /// The road -> output response `C (j w I - A)^-1 B + D` at `frequency_hz` (outputs x
    /// inputs).
    pub fn frequency_response(&self, frequency_hz: f64) -> DMatrix<nalgebra::Complex<f64>> {
        let c = self.c.map(|v| nalgebra::Complex::new(v, 0.0));
        crate::recovery::transfer(&self.a, &self.b, &c, Some(&self.d), frequency_hz)
    }

    /// How many independent road inputs the outputs resolve: the numerical rank of the
    /// road -> sensor response `C (j w I - A)^-1 B + D` at 1 and 10 Hz (the band where roads
    /// excite accelerations), singular values above 1e-9 of the largest. A recovery needs as
    /// many as the model has roads: one body sensor cannot tell four wheels' roads apart.
    pub fn resolved_inputs(&self) -> usize {
        let c = self.c.map(|v| nalgebra::Complex::new(v, 0.0));
        [1.0, 10.0]
            .iter()
            .map(|&f| {
                let g = crate::recovery::transfer(&self.a, &self.b, &c, Some(&self.d), f);
                let sv = g.singular_values();
                let top = sv.iter().fold(0.0f64, |m, v| m.max(*v));
                sv.iter().filter(|v| top > 0.0 && **v > 1e-9 * top).count()
            })
            .max()
            .unwrap_or(0)
    }
}
