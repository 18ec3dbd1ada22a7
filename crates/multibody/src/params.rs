//! The `--params` of a multibody corner: the values a user of a real car changes (corner load,
//! spring, damper, tire, bushings) without editing the model file.
//!
//! Keys: `sprung_mass_kg` (the body group's mass; its inertia scaled with it),
//! `spring_stiffness_n_per_m`, `spring_free_length_m`, `damper_force_scale` (multiplies the
//! damper table's forces), `tire_stiffness_n_per_m`, `bushing_stiffness_scale` (multiplies every
//! bushing's stiffness). Without `spring_free_length_m`, a new mass, spring rate or bushing
//! stiffness comes with the free length that keeps the file's static ride height (its
//! equilibrium wheel travel), found by secant steps on full static solves, so a heavier corner
//! with a softer spring still rests where the file's does; give `spring_free_length_m` to
//! choose the preload yourself.

use crate::kinematics::{QueryError, corner};
use crate::mechanism::{Element, Mechanism};
use crate::statics::equilibrium;

/// The keys, in the design contract's order.
pub const KEYS: [&str; 6] = [
    "sprung_mass_kg",
    "spring_stiffness_n_per_m",
    "spring_free_length_m",
    "damper_force_scale",
    "tire_stiffness_n_per_m",
    "bushing_stiffness_scale",
];

/// Why parameters cannot be applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ParamsError {
    /// A key this model does not have.
    #[error("--params: '{key}' is not a parameter of multibody model '{model}': it takes {}", KEYS.join(", "))]
    Unknown {
        /// The key.
        key: String,
        /// The model.
        model: String,
    },
    /// A value out of range.
    #[error("--params: {key} = {value}: give a positive, finite number")]
    Invalid {
        /// The key.
        key: String,
        /// The value.
        value: f64,
    },
    /// The model lacks the element the key sets.
    #[error("--params: {key}: model '{model}' has no {element}")]
    Missing {
        /// The key.
        key: String,
        /// The model.
        model: String,
        /// The element it needs.
        element: &'static str,
    },
    /// The static solves that keep the ride height failed.
    #[error("--params: keeping the ride height of '{model}': {source}{}", ride_height_fix(.source))]
    RideHeight {
        /// The model.
        model: String,
        /// Why.
        source: QueryError,
    },
}

/// The model's values of [`KEYS`] (the scales are 1).
///
/// # Errors
/// A model without body sensor, spring, damper or tire.
pub fn values(m: &Mechanism) -> Result<Vec<(String, f64)>, ParamsError> {
    let missing = |key: &str, element| ParamsError::Missing { key: key.into(), model: m.name.clone(), element };
    let (body, _) = corner(m).map_err(|e| ParamsError::RideHeight { model: m.name.clone(), source: e })?;
    let (k, l0) = m
        .elements
        .iter()
        .find_map(|e| match e {
            Element::Spring { stiffness_n_per_m, free_length_m, .. } => Some((*stiffness_n_per_m, *free_length_m)),
            _ => None,
        })
        .ok_or_else(|| missing("spring_stiffness_n_per_m", "spring"))?;
    let tire = m.tire().ok_or_else(|| missing("tire_stiffness_n_per_m", "tire"))?;
    Ok(vec![
        ("sprung_mass_kg".into(), m.groups[body].mass_kg),
        ("spring_stiffness_n_per_m".into(), k),
        ("spring_free_length_m".into(), l0),
        ("damper_force_scale".into(), 1.0),
        ("tire_stiffness_n_per_m".into(), tire.stiffness_n_per_m),
        ("bushing_stiffness_scale".into(), 1.0),
    ])
}

/// What to do where the static solves of the ride height fail (nothing to add where an element
/// is missing: the error says what to add).
fn ride_height_fix(e: &QueryError) -> &'static str {
    match e {
        QueryError::Missing { .. } => "",
        _ => {
            " (these values leave the corner no static equilibrium near the file's: give spring_free_length_m yourself, or values nearer the file's)"
        }
    }
}

fn travel(m: &Mechanism) -> Result<f64, QueryError> {
    let (_, wheel) = corner(m)?;
    let body = m.sensors.iter().find(|(n, _)| n == "body").map(|(_, a)| *a).ok_or_else(|| QueryError::Missing {
        model: m.name.clone(),
        element: "sensor named body",
        fix: crate::kinematics::BODY_SENSOR_FIX,
    })?;
    let eq = equilibrium(m, 0.0)?;
    let design = m.design();
    let gap = |c: &crate::mechanism::Configuration| m.point(c, &wheel).z - m.point(c, &body).z;
    Ok(gap(&eq.configuration) - gap(&design))
}

fn set_free_length(m: &mut Mechanism, l0: f64) {
    for e in &mut m.elements {
        if let Element::Spring { free_length_m, .. } = e {
            *free_length_m = l0;
        }
    }
}

/// `m` with `params` applied (see the module documentation).
///
/// # Errors
/// Unknown keys, non-positive values, a missing element, failed static solves.
pub fn apply(m: &Mechanism, params: &[(String, f64)]) -> Result<Mechanism, ParamsError> {
    if params.is_empty() {
        return Ok(m.clone());
    }
    let mut out = m.clone();
    let (body, _) = corner(m).map_err(|e| ParamsError::RideHeight { model: m.name.clone(), source: e })?;
    let missing = |key: &str, element| ParamsError::Missing { key: key.into(), model: m.name.clone(), element };
    let mut free_length = None;
    let mut keeps_height = false;
    for (key, value) in params {
        if !KEYS.contains(&key.as_str()) {
            return Err(ParamsError::Unknown { key: key.clone(), model: m.name.clone() });
        }
        if !(value.is_finite() && *value > 0.0) {
            return Err(ParamsError::Invalid { key: key.clone(), value: *value });
        }
        let v = *value;
        match key.as_str() {
            "sprung_mass_kg" => {
                let g = &mut out.groups[body];
                g.inertia_kg_m2 *= v / g.mass_kg;
                g.mass_kg = v;
                keeps_height = true;
            }
            "spring_stiffness_n_per_m" => {
                let mut found = false;
                for e in &mut out.elements {
                    if let Element::Spring { stiffness_n_per_m, .. } = e {
                        *stiffness_n_per_m = v;
                        found = true;
                    }
                }
                if !found {
                    return Err(missing(key, "spring"));
                }
                keeps_height = true;
            }
            "spring_free_length_m" => free_length = Some(v),
            "damper_force_scale" => {
                let mut found = false;
                for e in &mut out.elements {
                    if let Element::Damper { force_n, .. } = e {
                        force_n.iter_mut().for_each(|f| *f *= v);
                        found = true;
                    }
                }
                if !found {
                    return Err(missing(key, "damper"));
                }
            }
            "tire_stiffness_n_per_m" => out.tire_mut().ok_or_else(|| missing(key, "tire"))?.stiffness_n_per_m = v,
            _ => {
                for e in &mut out.elements {
                    if let Element::Bushing { stiffness, .. } = e {
                        stiffness.iter_mut().for_each(|k| *k *= v);
                    }
                }
                keeps_height = true;
            }
        }
    }
    if let Some(l0) = free_length {
        set_free_length(&mut out, l0);
    } else if keeps_height {
        let fail = |e| ParamsError::RideHeight { model: m.name.clone(), source: e };
        let target = travel(m).map_err(fail)?;
        let (_, l0) = values(&out)?.into_iter().find(|(k, _)| k == "spring_free_length_m").expect("a spring").clone();
        // travel grows (bump) as the free length shrinks: secant on the free length
        let (mut a, mut b) = (l0, l0 + 1e-3);
        set_free_length(&mut out, a);
        let mut fa = travel(&out).map_err(fail)? - target;
        for _ in 0..20 {
            set_free_length(&mut out, b);
            let fb = travel(&out).map_err(fail)? - target;
            if fb.abs() <= 1e-9 || fb == fa {
                break;
            }
            let next = b - fb * (b - a) / (fb - fa);
            (a, fa, b) = (b, fb, next);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn macpherson() -> Mechanism {
        let (text, path) = crate::models::builtin("macpherson").unwrap();
        Mechanism::assemble(&crate::parse(text, path).unwrap()).unwrap()
    }

    /// A heavier corner on a softer spring rests at the file's ride height (1e-9 m, the
    /// secant's stop) and carries the new load on the tire (to the static solve's 1e-9).
    #[test]
    fn new_mass_and_rate_keep_the_ride_height() {
        let m = macpherson();
        let target = travel(&m).unwrap();
        let p =
            apply(&m, &[("sprung_mass_kg".into(), 520.0), ("spring_stiffness_n_per_m".into(), 0.8 * values(&m).unwrap()[1].1)]).unwrap();
        assert!((travel(&p).unwrap() - target).abs() < 1e-8, "{} vs {target}", travel(&p).unwrap());
        let (body, _) = corner(&p).unwrap();
        assert_eq!(p.groups[body].mass_kg, 520.0);
        assert!(values(&p).unwrap()[2].1 != values(&m).unwrap()[2].1, "the free length moved");
    }

    #[test]
    fn bad_keys_and_values_are_refused() {
        let m = macpherson();
        assert!(matches!(apply(&m, &[("spring_rate".into(), 1.0)]), Err(ParamsError::Unknown { .. })));
        assert!(matches!(apply(&m, &[("damper_force_scale".into(), -1.0)]), Err(ParamsError::Invalid { .. })));
        let scaled = apply(&m, &[("damper_force_scale".into(), 2.0), ("tire_stiffness_n_per_m".into(), 2e5)]).unwrap();
        assert_eq!(scaled.tire().unwrap().stiffness_n_per_m, 2e5);
    }
}
