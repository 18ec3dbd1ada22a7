//! The element laws against their energies and their Jacobians against differences.

use super::*;

fn corner(name: &str) -> Mechanism {
    let (text, path) = crate::models::builtin(name).unwrap();
    Mechanism::assemble(&crate::parse(text, path).unwrap()).unwrap()
}

/// Every conservative element's wrench is minus the gradient of its energy, by central
/// differences of [`Element::energy`] along each of the 6 n coordinates of
/// [`Configuration::perturbed`] (world-frame translation and rotation of each group), at
/// configurations displaced from design by up to 8 mm and 0.04 rad per group, with the road
/// 1 cm into the tire. Tolerance 1e-8 of the element's largest wrench component: the
/// difference quotient with step 1e-6 m (rad) is exact to well below it (truncation
/// h^2 E''' and rounding eps E / h; the check passes at 1e-9), while the bushing's former
/// `-K theta` moment, conservative only to first order in the rotation, missed by 3e-4 of
/// the MacPherson front bushing's largest component.
#[test]
fn every_conservative_force_is_minus_the_gradient_of_its_energy() {
    let mut checked = 0;
    for name in ["double-wishbone", "macpherson", "quarter-car-urdf"] {
        let m = corner(name);
        let zero = vec![0.0; 6 * m.moving()];
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..4 {
            let delta: Vec<f64> = (0..6 * m.moving()).map(|k| if k % 6 < 3 { 0.008 * uniform() } else { 0.04 * uniform() }).collect();
            let c = m.design().perturbed(&delta);
            let road_m = m.tire().map_or(0.0, |t| m.point(&c, &t.centre).z - t.unloaded_radius_m + 0.01);
            for element in m.elements.iter().filter(|e| e.is_conservative()) {
                let mut wrench = vec![0.0; 6 * m.moving()];
                element.add_wrenches(&m, &c, &zero, road_m, &mut wrench);
                let scale = wrench.iter().fold(0.0f64, |a, w| a.max(w.abs()));
                let h = 1e-6;
                for j in 0..wrench.len() {
                    let mut step = zero.clone();
                    step[j] = h;
                    let plus = element.energy(&m, &c.perturbed(&step), road_m);
                    step[j] = -h;
                    let minus = element.energy(&m, &c.perturbed(&step), road_m);
                    let gradient = (plus - minus) / (2.0 * h);
                    assert!(
                        (wrench[j] + gradient).abs() <= 1e-8 * scale.max(1e-3),
                        "{name}, {element:?}: coordinate {j}: wrench {} but -dE/dq {}",
                        wrench[j],
                        -gradient
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 4 * (2 + 2 + 2), "{checked} elements checked");
}

/// Every element's analytic Jacobian ([`Element::add_jacobian`]) against central
/// differences of its wrenches, in each of the 6 n coordinates of [`Configuration::perturbed`]
/// and each twist, at configurations displaced from design by up to 8 mm and 0.04 rad per
/// group, twists up to 0.5 m/s and 2 rad/s (so the velocity-dependent position terms and
/// the damper table away from its nodes are exercised), the road 1 cm into the tire.
/// Tolerance 1e-7 of the element's largest derivative: the difference quotient with step
/// 1e-6 is exact to far below it (truncation h^2 times the third derivative, rounding
/// eps f / h); a wrong term (a missing `[f]x [s]x` geometric stiffness, `J_l^-1` for
/// `J_l^-T`) shows at 1e-3 or more.
#[test]
fn every_element_jacobian_matches_central_differences_of_its_wrenches() {
    let mut worst = 0.0f64;
    let mut checked = 0;
    for name in ["double-wishbone", "macpherson", "quarter-car-urdf"] {
        let m = corner(name);
        let columns = 6 * m.moving();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..4 {
            let delta: Vec<f64> = (0..columns).map(|k| if k % 6 < 3 { 0.008 * uniform() } else { 0.04 * uniform() }).collect();
            let twist: Vec<f64> = (0..columns).map(|k| if k % 6 < 3 { 0.5 * uniform() } else { 2.0 * uniform() }).collect();
            let c = m.design().perturbed(&delta);
            let road_m = m.tire().map_or(0.0, |t| m.point(&c, &t.centre).z - t.unloaded_radius_m + 0.01);
            for element in &m.elements {
                let (mut position, mut velocity) = (DMatrix::zeros(columns, columns), DMatrix::zeros(columns, columns));
                element.add_jacobian(&m, &c, &twist, road_m, &mut WrenchJacobian { position: &mut position, velocity: &mut velocity });
                let scale = position.amax().max(velocity.amax()).max(1e-3);
                let wrench = |c: &Configuration, v: &[f64]| {
                    let mut w = vec![0.0; columns];
                    element.add_wrenches(&m, c, v, road_m, &mut w);
                    w
                };
                let h = 1e-6;
                for j in 0..columns {
                    let mut step = vec![0.0; columns];
                    step[j] = h;
                    let plus = wrench(&c.perturbed(&step), &twist);
                    step[j] = -h;
                    let minus = wrench(&c.perturbed(&step), &twist);
                    let mut faster = twist.clone();
                    faster[j] += h;
                    let v_plus = wrench(&c, &faster);
                    faster[j] -= 2.0 * h;
                    let v_minus = wrench(&c, &faster);
                    for i in 0..columns {
                        for (analytic, difference, what) in [
                            (position[(i, j)], (plus[i] - minus[i]) / (2.0 * h), "configuration"),
                            (velocity[(i, j)], (v_plus[i] - v_minus[i]) / (2.0 * h), "twist"),
                        ] {
                            let error = (analytic - difference).abs() / scale;
                            worst = worst.max(error);
                            assert!(
                                error <= 1e-7,
                                "{name}, {element:?}: d wrench[{i}] / d {what}[{j}]: analytic {analytic}, difference {difference}"
                            );
                        }
                    }
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 4 * (3 + 3 + 3), "{checked} elements checked");
    eprintln!("element Jacobians: worst relative difference {worst:.2e} over {checked} elements");
}

#[test]
fn table_slope_is_the_segment_slope_and_the_mean_at_a_node() {
    let v = [-1.0, 0.0, 1.0];
    let f = [-100.0, 0.0, 300.0];
    assert_eq!(table_slope(&v, &f, 0.5), 300.0);
    assert_eq!(table_slope(&v, &f, -0.5), 100.0);
    assert_eq!(table_slope(&v, &f, 0.0), 200.0);
    assert_eq!(table_slope(&v, &f, 5.0), 300.0);
    assert_eq!(table_slope(&v, &f, -1.0), 100.0);
}

#[test]
fn damper_table_interpolates_and_extrapolates_linearly() {
    let v = [-1.0, 0.0, 1.0];
    let f = [-100.0, 0.0, 300.0];
    assert_eq!(table_force(&v, &f, 0.5), 150.0);
    assert_eq!(table_force(&v, &f, -0.5), -50.0);
    assert_eq!(table_force(&v, &f, 2.0), 600.0);
    assert_eq!(table_force(&v, &f, -3.0), -300.0);
}

/// The segment-hinted lookup is the binary search's, bit for bit, from every start (valid or
/// not) and at every velocity: nodes, between them, beyond both ends, NaN.
#[test]
fn the_hinted_damper_lookup_is_the_binary_search() {
    let v = [-1.5, -0.4, -0.1, 0.0, 0.1, 0.4, 1.5];
    let f = [-441.0, -150.0, -40.0, 0.0, 90.0, 250.0, 600.0];
    let mut probes: Vec<f64> = (-400..=400).map(|i| f64::from(i) * 0.005).collect();
    probes.extend(v);
    probes.push(f64::NAN);
    for start in 0..v.len() + 2 {
        for &x in &probes {
            let mut segment = start;
            let hinted = table_force_from(&v, &f, x, &mut segment);
            let searched = table_force(&v, &f, x);
            assert!(hinted.to_bits() == searched.to_bits(), "start {start}, v {x}: {hinted} against {searched}");
            assert!((1..v.len()).contains(&segment), "start {start}, v {x}: segment {segment}");
        }
    }
}

/// A table's kinks are the nodes where its slope changes: the MacPherson corner's table
/// (models/macpherson.urdf) has 15 inner nodes but three kinks, at -0.1, 0 and 0.1 m/s; its
/// other nodes join segments whose slopes differ by the rounding of the forces to 1 mN (7e-5
/// of the slope), below [`KINK_SLOPE_CHANGE`]. A node counts as below a velocity equal to it.
#[test]
fn a_tables_kinks_are_where_its_slope_changes() {
    let v = [-1.5, -1.0, -0.5, -0.3, -0.2, -0.1, -0.05, -0.025, 0.0, 0.025, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 1.5];
    let f = [
        -441.407, -305.357, -169.307, -114.887, -87.677, -60.467, -30.233, -15.117, 0.0, 35.222, 70.444, 140.888, 204.287, 267.686,
        394.485, 711.482, 1028.479,
    ];
    for (x, kinks) in [(-2.0, 0), (-0.11, 0), (-0.1, 1), (-0.05, 1), (-1e-9, 1), (0.0, 2), (0.099, 2), (0.1, 3), (5.0, 3)] {
        assert_eq!(table_kinks_below(&v, &f, x), kinks, "v {x}");
    }
    // a straight table has none
    let straight = v.map(|x| 800.0 * x);
    assert!(v.iter().all(|&x| table_kinks_below(&v, &straight, x) == 0));
}
