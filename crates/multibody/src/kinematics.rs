//! Wheel-travel kinematics and the static report, as `kinematics_test` in the vehicle files
//! defines them: body held at design, gravity and tire off, wheel-centre height prescribed,
//! every other element active, quasi-static.
//!
//! Measures (left corner): camber (deg) positive when the wheel top leans outboard (+y),
//! `-atan2(a_z, a_y)` for the spin axis `a` (the wheel's local y); toe (deg) positive toe-in,
//! `atan2(a_x, a_y)`; track change: y displacement of the contact point (wheel centre plus
//! `contact_radius` along the in-plane downward direction), positive outboard; spring and damper
//! length between their points; motion ratio `d(compression) / d(travel)` at design by central
//! differences over +-0.1 mm.

use crate::constraints::Row;
use crate::forces::Inputs;
use crate::mechanism::{Attachment, Configuration, Element, Mechanism};
use crate::statics::{Problem, Solution, SolveError, ground_origin, solve};
use nalgebra::Vector3;

/// Why a kinematic or static query cannot be answered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum QueryError {
    /// The model lacks an element the query needs.
    #[error("model '{model}' has no {element}{fix}")]
    Missing {
        /// The model.
        model: String,
        /// What it lacks (`sensor named body`, `tire`).
        element: &'static str,
        /// How to add it (empty, or `: add ...`).
        fix: &'static str,
    },
    /// The loaded-equilibrium iteration ended before any solve.
    #[error("no loaded equilibrium reached toward travel {travel_m} m")]
    NoLoadedEquilibrium {
        /// The travel asked for, m.
        travel_m: f64,
    },
    /// A sweep's point the mechanism cannot be assembled at (its loops do not close there).
    #[error(
        "wheel travel {travel_m} m is beyond the mechanism's reach (the assembly there failed: {source}); the sweep reached {reached_m} m on that side: choose a --travel-m range within it"
    )]
    Unreachable {
        /// The travel asked for, m.
        travel_m: f64,
        /// The largest travel on the same side that was solved (0 for none), m.
        reached_m: f64,
        /// The failed solve.
        source: SolveError,
    },
    /// The solve failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// How to add the body sensor a query needs.
pub const BODY_SENSOR_FIX: &str = ": add <roadrec:sensor name=\"body\" .../>";

/// One point of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicsPoint {
    /// Wheel-centre travel from design, m (+ bump).
    pub wheel_travel_m: f64,
    /// Camber, deg.
    pub camber_deg: f64,
    /// Toe, deg (+ in).
    pub toe_deg: f64,
    /// Track change, m (+ outboard).
    pub track_change_m: f64,
    /// Spring length, m.
    pub spring_length_m: f64,
    /// Damper length, m.
    pub damper_length_m: f64,
}

/// A sweep with motion ratios.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Points in travel order.
    pub points: Vec<KinematicsPoint>,
    /// Spring motion ratio at design.
    pub motion_ratio_spring: f64,
    /// Damper motion ratio at design.
    pub motion_ratio_damper: f64,
}

/// The body and wheel of a corner: the links of the sensors named "body" and "wheel" (or the
/// tire's link for the wheel).
pub fn corner(m: &Mechanism) -> Result<(usize, Attachment), QueryError> {
    let body = m.sensors.iter().find(|(n, _)| n == "body").map(|(_, a)| a.group).ok_or_else(|| QueryError::Missing {
        model: m.name.clone(),
        element: "sensor named body",
        fix: BODY_SENSOR_FIX,
    })?;
    let wheel = m
        .tire()
        .map(|t| t.centre)
        .or_else(|| m.sensors.iter().find(|(n, _)| n == "wheel").map(|(_, a)| *a))
        .ok_or_else(|| QueryError::Missing { model: m.name.clone(), element: "tire or wheel sensor", fix: "" })?;
    Ok((body, wheel))
}

fn line_length(m: &Mechanism, c: &Configuration, kind: &str) -> f64 {
    m.elements
        .iter()
        .find_map(|e| match (e, kind) {
            (Element::Spring { ends, .. }, "spring") | (Element::Damper { ends, .. }, "damper") => {
                Some((m.point(c, &ends[1]) - m.point(c, &ends[0])).norm())
            }
            _ => None,
        })
        .unwrap_or(f64::NAN)
}

fn travel_problem(m: &Mechanism, body: usize, wheel: Attachment, z: f64) -> Problem {
    let _ = m;
    Problem {
        inputs: Inputs { road_m: 0.0, gravity: false, tire: false },
        held: vec![body],
        extra: vec![(Row::Point { ends: [ground_origin(), wheel], axis: 2 }, z)],
    }
}

fn measure(
    m: &Mechanism,
    c: &Configuration,
    wheel: Attachment,
    design: &Configuration,
    contact_radius_m: f64,
    travel: f64,
) -> KinematicsPoint {
    let rotation = if wheel.group == 0 { nalgebra::UnitQuaternion::identity() } else { c.rotation[wheel.group - 1] };
    let a = rotation * Vector3::y();
    let contact = |cfg: &Configuration| {
        let r = if wheel.group == 0 { nalgebra::UnitQuaternion::identity() } else { cfg.rotation[wheel.group - 1] };
        let axis = r * Vector3::y();
        let down = -Vector3::z() + axis * axis.z;
        m.point(cfg, &wheel) + contact_radius_m * down.normalize()
    };
    KinematicsPoint {
        wheel_travel_m: travel,
        camber_deg: (-a.z.atan2(a.y)).to_degrees(),
        toe_deg: a.x.atan2(a.y).to_degrees(),
        track_change_m: contact(c).y - contact(design).y,
        spring_length_m: line_length(m, c, "spring"),
        damper_length_m: line_length(m, c, "damper"),
    }
}

/// Static equilibrium displaced by `travel_m` of wheel travel (+ bump): the corner on the road
/// at 0 under gravity, its body sensor point held `travel_m` below its equilibrium height by
/// one extra row, whose multiplier is the dead vertical load that would hold it there (a
/// heavier or lighter corner load). Returns the solution with the mechanism's own multipliers
/// only (the load is a constant force: it adds no stiffness, so the linearisation about this
/// configuration is the loaded corner's) and the wheel travel reached, body-to-wheel, m: the
/// body's drop is adjusted by secant steps until it equals `travel_m` to 1e-9 relative (the tire
/// deflects under the load too).
///
/// # Errors
/// A model without body sensor or wheel; a solve that does not converge.
pub fn loaded_equilibrium(m: &Mechanism, travel_m: f64) -> Result<(Solution, f64), QueryError> {
    let (_, wheel) = corner(m)?;
    let body = m.sensors.iter().find(|(n, _)| n == "body").map(|(_, a)| *a).ok_or_else(|| QueryError::Missing {
        model: m.name.clone(),
        element: "sensor named body",
        fix: BODY_SENSOR_FIX,
    })?;
    let start = crate::statics::equilibrium(m, 0.0)?;
    if travel_m == 0.0 {
        return Ok((start, 0.0));
    }
    let z_body = m.point(&start.configuration, &body).z;
    let gap = |c: &Configuration| m.point(c, &wheel).z - m.point(c, &body).z;
    // the body's drop that gives `travel_m` body-to-wheel: the tire deflects too, so a few
    // secant steps on the drop (the relation is smooth and nearly linear)
    let (mut drop, mut previous): (f64, Option<(f64, f64)>) = (travel_m, None);
    let mut configuration = start.configuration.clone();
    let mut last = None;
    for _ in 0..8 {
        let problem = Problem {
            inputs: Inputs::default(),
            held: vec![],
            extra: vec![(Row::Point { ends: [ground_origin(), body], axis: 2 }, z_body - drop)],
        };
        let mut solution = solve(m, &problem, &configuration)?;
        let reached = gap(&solution.configuration) - gap(&start.configuration);
        configuration = solution.configuration.clone();
        solution.multipliers.truncate(m.rows.len());
        let done = (reached - travel_m).abs() <= 1e-9 * (1.0 + travel_m.abs());
        let next = match previous {
            Some((d0, r0)) if reached != r0 => drop + (travel_m - reached) * (drop - d0) / (reached - r0),
            _ => drop * travel_m / reached,
        };
        previous = Some((drop, reached));
        last = Some((solution, reached));
        if done || !next.is_finite() {
            break;
        }
        drop = next;
    }
    let (solution, reached) = last.ok_or(QueryError::NoLoadedEquilibrium { travel_m })?;
    Ok((solution, reached))
}

/// Sweeps wheel travel over `travels_m` (any order; solved by continuation from design).
///
/// # Errors
/// A model without body sensor or wheel; a solve that does not converge.
pub fn sweep(m: &Mechanism, travels_m: &[f64], contact_radius_m: f64) -> Result<Sweep, QueryError> {
    let (body, wheel) = corner(m)?;
    let design = m.design();
    let z0 = m.point(&design, &wheel).z;
    let solve_at = |start: &Configuration, travel: f64| -> Result<Solution, SolveError> {
        solve(m, &travel_problem(m, body, wheel, z0 + travel), start)
    };
    // the reference of the "change" channels: the corner solved at zero travel (the design
    // hardpoints need not close the loops exactly, so the design itself would give the
    // MacPherson corner 0.31 mm of track change at zero travel)
    let reference = solve_at(&design, 0.0)?.configuration;
    let mut order: Vec<usize> = (0..travels_m.len()).collect();
    order.sort_by(|&a, &b| travels_m[a].abs().total_cmp(&travels_m[b].abs()));
    let mut points: Vec<Option<KinematicsPoint>> = vec![None; travels_m.len()];
    let (mut up, mut down) = (design.clone(), design.clone());
    let (mut reached_up, mut reached_down) = (0.0_f64, 0.0_f64);
    for i in order {
        let t = travels_m[i];
        let start = if t >= 0.0 { &up } else { &down };
        let s = solve_at(start, t).map_err(|source| QueryError::Unreachable {
            travel_m: t,
            reached_m: if t >= 0.0 { reached_up } else { reached_down },
            source,
        })?;
        points[i] = Some(measure(m, &s.configuration, wheel, &reference, contact_radius_m, t));
        if t >= 0.0 {
            (up, reached_up) = (s.configuration, t);
        } else {
            (down, reached_down) = (s.configuration, t);
        }
    }
    let h = 1e-4;
    let plus = solve_at(&design, h)?.configuration;
    let minus = solve_at(&design, -h)?.configuration;
    let ratio = |kind: &str| -(line_length(m, &plus, kind) - line_length(m, &minus, kind)) / (2.0 * h);
    Ok(Sweep { points: points.into_iter().flatten().collect(), motion_ratio_spring: ratio("spring"), motion_ratio_damper: ratio("damper") })
}

/// The static report of `roadrec equilibrium`.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticReport {
    /// Body (sprung-mass) centre of mass height, m.
    pub body_com_z_m: f64,
    /// Wheel-centre height, m.
    pub wheel_centre_z_m: f64,
    /// Spring length, m.
    pub spring_length_m: f64,
    /// Damper length, m.
    pub damper_length_m: f64,
    /// Tire deflection `R0 - (z_wc - z_road)`, m.
    pub tire_deflection_m: f64,
    /// Tire force, N.
    pub tire_force_n: f64,
    /// Newton iterations.
    pub iterations: usize,
}

/// Static equilibrium report.
///
/// # Errors
/// A model without body sensor, wheel or tire; a solve that does not converge.
pub fn static_report(m: &Mechanism) -> Result<(StaticReport, Solution), QueryError> {
    let (_, wheel) = corner(m)?;
    let body_sensor = m.sensors.iter().find(|(n, _)| n == "body").map(|(_, a)| *a).ok_or_else(|| QueryError::Missing {
        model: m.name.clone(),
        element: "sensor named body",
        fix: BODY_SENSOR_FIX,
    })?;
    let tire = m.tire().ok_or_else(|| QueryError::Missing { model: m.name.clone(), element: "tire", fix: "" })?;
    let s = crate::statics::equilibrium(m, 0.0)?;
    let c = &s.configuration;
    let wc = m.point(c, &wheel).z;
    let deflection = tire.unloaded_radius_m - wc;
    let body_com = if body_sensor.group == 0 { 0.0 } else { c.position_m[body_sensor.group - 1].z };
    Ok((
        StaticReport {
            body_com_z_m: body_com,
            wheel_centre_z_m: wc,
            spring_length_m: line_length(m, c, "spring"),
            damper_length_m: line_length(m, c, "damper"),
            tire_deflection_m: deflection,
            tire_force_n: tire.stiffness_n_per_m * deflection,
            iterations: s.iterations,
        },
        s,
    ))
}
