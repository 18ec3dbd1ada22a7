use super::*;

/// `out = c` moved by the twist `v` for `dt` (positions and rotations).
fn perturb_into(c: &Configuration, v: &[f64], dt: f64, out: &mut Configuration) {
    for i in 0..c.position_m.len() {
        let d = &v[6 * i..6 * i + 6];
        out.position_m[i] = c.position_m[i] + Vector3::new(d[0], d[1], d[2]) * dt;
        out.rotation[i] = UnitQuaternion::from_scaled_axis(Vector3::new(d[3], d[4], d[5]) * dt) * c.rotation[i];
    }
}

/// Both corners and the reference quarter car, assembled, with their names.
fn models() -> [(Mechanism, &'static str); 3] {
    [
        (crate::models::MACPHERSON, "macpherson"),
        (crate::models::DOUBLE_WISHBONE, "double-wishbone"),
        (crate::models::QUARTER_CAR, "quarter-car"),
    ]
    .map(|(text, name)| (Mechanism::assemble(&crate::parse(text, name).unwrap()).unwrap(), name))
}

/// Each row's analytic `Jdot v` agrees with a central difference of `J v` along the motion
/// (step 1e-5 s: truncation ~h^2 |v|^3, rounding ~1e-16 / h; both below 1e-6 here) at
/// twists of order 1 m/s and 3 rad/s, for every row of both corners and of the reference
/// quarter car.
#[test]
fn analytic_acceleration_bias_matches_difference_of_the_jacobian() {
    for (m, name) in models() {
        let d = Dynamics::new(&m).unwrap();
        let y = d.equilibrium_state(0.02).unwrap();
        let n = m.moving();
        let c = d.configuration(&y);
        let v: Vec<f64> = (0..6 * n).map(|k| if k % 6 < 3 { (k as f64 * 0.9).sin() } else { 3.0 * (k as f64 * 1.3).cos() }).collect();
        let h = 1e-5;
        let (mut cp, mut cm) = (c.clone(), c.clone());
        perturb_into(&c, &v, h, &mut cp);
        perturb_into(&c, &v, -h, &mut cm);
        let vv = DVector::from_column_slice(&v);
        let reference = (m.constraint_jacobian(&cp) * &vv - m.constraint_jacobian(&cm) * &vv) / (2.0 * h);
        for (k, (row, _)) in m.rows.iter().enumerate() {
            let analytic = row.acceleration_bias(&c, &v);
            assert!(
                (analytic - reference[k]).abs() <= 1e-6 * (1.0 + reference[k].abs()),
                "{name} row {k} ({row:?}): {analytic} vs {}",
                reference[k]
            );
        }
    }
}

#[test]
fn cholesky_solves_and_refuses_indefinite() {
    let a = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0]);
    let x = DVector::from_vec(vec![1.0, -2.0, 0.5]);
    let mut b = &a * &x;
    let mut s = a.clone();
    assert!(cholesky_factor_in_place(&mut s));
    cholesky_solve_factored(&s, &mut b);
    assert!((b - x).amax() < 1e-14);
    let mut singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
    assert!(!cholesky_factor_in_place(&mut singular));
    // the corner's size, against nalgebra's Cholesky: `B B^T + I` from a fixed pattern, to the
    // round-off of a condition number near 1e2 (the two order their sums differently)
    let n = 17;
    let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4);
    let a = &b * b.transpose() + DMatrix::identity(n, n);
    let x = DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin());
    let mut rhs = &a * &x;
    let reference = a.clone().cholesky().expect("positive definite").solve(&rhs);
    let mut s = a.clone();
    assert!(cholesky_factor_in_place(&mut s));
    cholesky_solve_factored(&s, &mut rhs);
    assert!((&rhs - &reference).amax() < 1e-13, "{rhs} vs {reference}");
    assert!((rhs - x).amax() < 1e-12);
}

/// The position terms kept between evaluations give exactly what a fresh workspace gives,
/// when only velocities change (reuse), when positions change (recompute) and when a
/// position changes and changes back to the same bits.
#[test]
fn kept_position_terms_equal_a_fresh_evaluation() {
    let m = Mechanism::assemble(&crate::parse(crate::models::MACPHERSON, "m").unwrap()).unwrap();
    let mut kept = Dynamics::new(&m).unwrap();
    let mut y = kept.equilibrium_state(0.01).unwrap();
    let fresh = |y: &[f64]| {
        let mut d = Dynamics::new(&m).unwrap();
        let (mut dy, mut acc) = (vec![0.0; y.len()], vec![0.0; 2]);
        let r = d.derivative(y, 0.003, &mut dy, &mut acc);
        (dy, acc, r)
    };
    let layout = kept.layout();
    let mut check = |y: &[f64]| {
        let (mut dy, mut acc) = (vec![0.0; y.len()], vec![0.0; 2]);
        let r = kept.derivative(y, 0.003, &mut dy, &mut acc);
        assert_eq!((dy, acc, r), fresh(y));
    };
    check(&y);
    y[layout.twists().start + 2] += 0.3;
    y[layout.twists().start + 9] -= 1.1;
    check(&y);
    y[2] += 1e-4;
    check(&y);
    let before = y.clone();
    y[layout.quaternion(0).start + 1] += 1e-5;
    check(&y);
    // back to the very same position (its kept factor is then exact; a position near it, as
    // `x + 1e-5 - 1e-5` may be, is refined: `nearby_positions_refine_to_a_fresh_evaluation`)
    y.copy_from_slice(&before);
    check(&y);
}

/// At positions within `NEARBY_POSITION` of an earlier one the multipliers come from the
/// earlier factor of `S`, refined: the derivative is a fresh workspace's to 1e-11 of its
/// largest entry (the refinement stops at a predicted 1e-12 relative error in the multipliers;
/// the constraint forces then move the accelerations by about that, times their ratio to the
/// largest acceleration). Moves of 1e-7 to 9e-7 m or rad, in positions and quaternions.
#[test]
fn nearby_positions_refine_to_a_fresh_evaluation() {
    for (m, name) in models() {
        let mut kept = Dynamics::new(&m).unwrap();
        let mut y = kept.equilibrium_state(0.01).unwrap();
        let layout = kept.layout();
        for (k, v) in y[layout.twists()].iter_mut().enumerate() {
            *v = 0.4 * (k as f64 * 0.7).sin();
        }
        let (mut dy, mut acc) = (vec![0.0; y.len()], vec![0.0; 2]);
        kept.derivative(&y, 0.003, &mut dy, &mut acc);
        for (step, scale) in [1e-7, 3e-7, 9e-7].into_iter().enumerate() {
            for (k, p) in y[layout.poses()].iter_mut().enumerate() {
                *p += scale * ((k + step) as f64 * 1.9).cos();
            }
            kept.derivative(&y, 0.003, &mut dy, &mut acc);
            let mut fresh = Dynamics::new(&m).unwrap();
            let (mut reference, mut reference_acc) = (vec![0.0; y.len()], vec![0.0; 2]);
            fresh.derivative(&y, 0.003, &mut reference, &mut reference_acc);
            let largest = reference.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
            let error = dy.iter().zip(&reference).fold(0.0_f64, |a, (x, r)| a.max((x - r).abs()));
            assert!(error <= 1e-11 * largest, "{name}, moved {scale}: {error:e} of {largest:e}");
        }
    }
}

/// The index-1 saddle-point system of the module documentation at configuration `c` and twists
/// `v`, with `Jdot v` given: `[M J^T; J 0]` and its right-hand side, dense.
fn saddle_point(m: &Mechanism, c: &Configuration, v: &[f64], jdot_v: DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let n = m.moving();
    let mut f = Vec::new();
    applied_into(m, c, v, &Inputs { road_m: 0.0, gravity: true, tire: true }, &mut f);
    let mass = m.mass_matrix(c);
    for i in 0..n {
        let omega = Vector3::new(v[6 * i + 3], v[6 * i + 4], v[6 * i + 5]);
        let inertia = mass.fixed_view::<3, 3>(6 * i + 3, 6 * i + 3).into_owned();
        let g = omega.cross(&(inertia * omega));
        for k in 0..3 {
            f[6 * i + 3 + k] -= g[k];
        }
    }
    let j = m.constraint_jacobian(c);
    let rows = j.nrows();
    let vv = DVector::from_column_slice(v);
    let phi = DVector::from_vec(m.constraint_values(c));
    let alpha = DEFAULT_BAUMGARTE_PER_S;
    let mut a = DMatrix::zeros(6 * n + rows, 6 * n + rows);
    a.view_mut((0, 0), (6 * n, 6 * n)).copy_from(&mass);
    a.view_mut((0, 6 * n), (6 * n, rows)).copy_from(&j.transpose());
    a.view_mut((6 * n, 0), (rows, 6 * n)).copy_from(&j);
    let mut b = DVector::zeros(6 * n + rows);
    b.rows_mut(0, 6 * n).copy_from(&DVector::from_vec(f));
    b.rows_mut(6 * n, rows).copy_from(&(-jdot_v - &j * &vv * (2.0 * alpha) - phi * (alpha * alpha)));
    (a, b)
}

/// The derivative agrees with a direct dense solve of the index-1 saddle-point system.
#[test]
fn derivative_matches_dense_saddle_point_solve() {
    let m = Mechanism::assemble(&crate::parse(crate::models::MACPHERSON, "m").unwrap()).unwrap();
    let mut d = Dynamics::new(&m).unwrap();
    let mut y = d.equilibrium_state(0.01).unwrap();
    let n = m.moving();
    let twists = d.layout().twists();
    for (k, v) in y[twists.clone()].iter_mut().enumerate() {
        *v = 0.01 * ((k as f64) * 0.7).sin();
    }
    let mut dy = vec![0.0; d.states()];
    let mut acc = vec![0.0; 2];
    d.derivative(&y, 0.0, &mut dy, &mut acc);
    // dense reference, `Jdot v` by central differences of `J v` along the motion
    let c = d.configuration(&y);
    let v = &y[twists.clone()];
    let vv = DVector::from_column_slice(v);
    let h = 1e-6;
    let mut cp = c.clone();
    let mut cm = c.clone();
    perturb_into(&c, v, h, &mut cp);
    perturb_into(&c, v, -h, &mut cm);
    let jdot_v = (m.constraint_jacobian(&cp) * &vv - m.constraint_jacobian(&cm) * &vv) / (2.0 * h);
    let (a, b) = saddle_point(&m, &c, v, jdot_v);
    let x = a.lu().solve(&b).unwrap();
    let scale = x.rows(0, 6 * n).amax();
    for k in 0..6 * n {
        // both solve the same well-conditioned system: agreement to ~1e-10 of the largest
        let a = dy[twists.start + k];
        assert!((a - x[k]).abs() <= 1e-9 * scale, "acceleration {k}: {a} vs {}", x[k]);
    }
}

/// The batch row evaluations, which keep the ends that consecutive rows share, give every
/// row's own value, gradient and `Jdot v` bit for bit, on the three models (a joint's rows
/// share their ends; consecutive joints do not).
#[test]
fn batch_row_evaluations_equal_each_rows_own() {
    for (m, name) in models() {
        let d = Dynamics::new(&m).unwrap();
        let mut y = d.equilibrium_state(0.02).unwrap();
        y[d.layout().quaternion(0).start + 1] += 1e-3;
        let c = d.configuration(&y);
        let n = m.moving();
        let v: Vec<f64> = (0..6 * n).map(|k| (k as f64 * 0.7).sin()).collect();
        let rows = m.rows.len();
        let (mut values, mut gradients, mut biases) = (vec![0.0; rows], DMatrix::zeros(rows, 6 * n), vec![0.0; rows]);
        crate::constraints::values_and_gradients(
            m.rows.iter().map(|(row, _)| row),
            &c,
            |k, value| values[k] = value,
            |k, group, translation, rotation| {
                if group > 0 {
                    for a in 0..3 {
                        gradients[(k, 6 * (group - 1) + a)] += translation[a];
                        gradients[(k, 6 * (group - 1) + 3 + a)] += rotation[a];
                    }
                }
            },
        );
        crate::constraints::acceleration_biases(m.rows.iter().map(|(row, _)| row), &c, &v, &mut biases);
        for (k, (row, _)) in m.rows.iter().enumerate() {
            let mut own = DMatrix::zeros(rows, 6 * n);
            row.gradient_into(&c, &mut own, k);
            assert_eq!(values[k], row.value(&c), "{name} row {k}");
            assert_eq!(gradients.row(k), own.row(k), "{name} row {k}");
            assert_eq!(biases[k], row.acceleration_bias(&c, &v), "{name} row {k}");
        }
    }
}

/// Redundant constraint rows (two shafts on revolute bearings coupled by a Cardan joint: 14 rows
/// of rank 11) make `S` singular: the derivative takes the least-squares path, with `S`
/// assembled from the row blocks, and its accelerations are the unique constrained ones, those
/// of the (singular but consistent) saddle-point system solved by SVD, to 1e-9 of the largest.
#[test]
fn redundant_rows_take_the_least_squares_path() {
    let text = include_str!("../../tests/shafts.urdf.in").replace(
        "{joint}",
        r#"<roadrec:joint name="cardan" type="universal" parent="input" child="output" xyz="0 0 0.5" axis1="1 0 0" axis2="0 0.8660254037844386 -0.5"/>"#,
    );
    let m = Mechanism::assemble(&crate::parse(&text, "shafts").unwrap()).unwrap();
    let mut d = Dynamics::new(&m).unwrap();
    let layout = d.layout();
    let twists = layout.twists();
    // the input turned 0.4 rad about its bearing, the output about its own to where the Cardan
    // joint's row (the last) vanishes, by secant steps: away from the angles where the speed
    // ratio is extremal, so a steady input spin accelerates the output
    let axis_out = Vector3::new(0.0, 0.5, 0.8660254037844386);
    let pivot_out = Vector3::new(0.0, 0.25, 0.9330127018922193);
    let turned = |input_rad: f64, output_rad: f64| {
        let mut c = m.design();
        for (g, axis, pivot, angle) in [(0, Vector3::z(), Vector3::zeros(), input_rad), (1, axis_out, pivot_out, output_rad)] {
            let r = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            c.position_m[g] = pivot + r * (c.position_m[g] - pivot);
            c.rotation[g] = r * c.rotation[g];
        }
        c
    };
    let cardan = |c: &Configuration| *m.constraint_values(c).last().unwrap();
    let (mut a0, mut a1) = (0.3, 0.4);
    for _ in 0..50 {
        let (f0, f1) = (cardan(&turned(0.4, a0)), cardan(&turned(0.4, a1)));
        if f1.abs() < 1e-15 || f1 == f0 {
            break;
        }
        (a0, a1) = (a1, a1 - f1 * (a1 - a0) / (f1 - f0));
    }
    let c = turned(0.4, a1);
    let phi_max = m.constraint_values(&c).iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    assert!(phi_max < 1e-12, "the loop closes: {phi_max}");
    // the input spinning at 2 rad/s; the output's rate from the Cardan row's gradient
    let j = m.constraint_jacobian(&c);
    let last = j.nrows() - 1;
    let along = |g: usize, axis: Vector3<f64>| (0..3).map(|k| j[(last, 6 * g + 3 + k)] * axis[k]).sum::<f64>();
    let rate = -2.0 * along(0, Vector3::z()) / along(1, axis_out);
    let mut y = vec![0.0; d.states()];
    for i in 0..m.moving() {
        let (p, q) = (c.position_m[i], c.rotation[i].quaternion());
        y[layout.position(i)].copy_from_slice(&[p.x, p.y, p.z]);
        y[layout.quaternion(i)].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    }
    y[twists.start + 5] = 2.0;
    for k in 0..3 {
        y[twists.start + 9 + k] = rate * axis_out[k];
    }
    let c = d.configuration(&y);
    let v = DVector::from_column_slice(&y[twists.clone()]);
    assert!((&j * &v).amax() < 1e-12, "the twists are consistent: {}", (&j * &v).amax());
    let (mut dy, mut acc) = (vec![0.0; d.states()], vec![]);
    d.derivative(&y, 0.0, &mut dy, &mut acc);
    assert!(!d.work.factored, "S is singular: the least-squares path");
    // the saddle-point system, solved by SVD
    let n = m.moving();
    let bias = m.rows.iter().map(|(row, _)| row.acceleration_bias(&c, &y[twists.clone()])).collect();
    let (a, b) = saddle_point(&m, &c, &y[twists.clone()], DVector::from_vec(bias));
    let x = a.svd(true, true).solve(&b, 1e-12).unwrap();
    let scale = x.rows(0, 6 * n).amax();
    // the output's angular acceleration, of order the spin squared times the speed ratio's slope
    // (0.54 rad/s^2): not a comparison of zeros
    assert!(scale > 0.1, "the shafts accelerate: {scale}");
    for k in 0..6 * n {
        let a = dy[twists.start + k];
        assert!((a - x[k]).abs() <= 1e-9 * scale, "acceleration {k}: {a} vs {}", x[k]);
    }
}
