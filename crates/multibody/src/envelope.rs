//! Tire enveloping: the effective road of a rigid tire (a cylinder of radius R and width w,
//! axis lateral) rolling over a road surface, computed once per profile with parry3d.
//!
//! The surface becomes a parry `HeightField` (parry's y is up: parry x = u, y = elevation,
//! z = v, centred on the grid). For each position along the road the cylinder is cast straight
//! down from above the highest point; where it first touches, its centre is at `y_c`, and the
//! effective road is `y_c - R`: the height a point-contact tire spring must see to feel the same
//! geometric contact. A flat road gives itself back; a step is rounded over `sqrt(2 R h)`; a
//! narrow pothole is bridged. Ignored: tire deformation (the tire is rigid), camber, and the
//! curvature of a curved reference line.

use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query::{ShapeCastOptions, cast_shapes};
use parry3d_f64::shape::{Cylinder, HeightField};
use parry3d_f64::utils::Array2;
use roadrec_road::Profile;
use roadrec_road::io::crg::CrgSurface;

/// Why enveloping failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvelopeError {
    /// A parameter outside its range.
    #[error("{0}")]
    Invalid(String),
    /// The tire does not land on the surface at a position.
    #[error(
        "the tire at u = {u_m:.3} m, v = {v_m:.3} m does not touch the surface (off-road or outside the grid): choose a lateral offset and width inside the road"
    )]
    NoContact {
        /// Position along, m.
        u_m: f64,
        /// Lateral position, m.
        v_m: f64,
    },
}

/// The enveloped profile of a rigid tire of `radius_m` and `width_m` centred at `lateral_m`,
/// at every grid position along the surface whose footprint lies on the grid.
///
/// # Errors
/// Non-positive radius or width; a surface with NaN (off-road) cells under the tire; a tire
/// wider than the surface.
pub fn envelope(surface: &CrgSurface, radius_m: f64, width_m: f64, lateral_m: f64) -> Result<Profile, EnvelopeError> {
    if !(radius_m > 0.0 && width_m > 0.0 && radius_m.is_finite() && width_m.is_finite() && lateral_m.is_finite()) {
        return Err(EnvelopeError::Invalid(format!(
            "tire radius {radius_m} m and width {width_m} m must be positive, lateral {lateral_m} finite"
        )));
    }
    let rows = surface.rows();
    let columns = surface.v_m.len();
    if rows < 2 || columns < 2 {
        return Err(EnvelopeError::Invalid("the surface needs at least 2 rows and 2 long sections".into()));
    }
    let (v_min, v_max) = (surface.v_m[0], surface.v_m[columns - 1]);
    if lateral_m - 0.5 * width_m < v_min - 1e-9 || lateral_m + 0.5 * width_m > v_max + 1e-9 {
        return Err(EnvelopeError::Invalid(format!(
            "the tire footprint {:.3} .. {:.3} m leaves the surface ({v_min} .. {v_max} m): narrow it or move --lateral-m",
            lateral_m - 0.5 * width_m,
            lateral_m + 0.5 * width_m
        )));
    }
    // uniform lateral grid required by the heightfield: resample the sections linearly
    let v_step = (v_max - v_min) / (columns - 1) as f64;
    let length = (rows - 1) as f64 * surface.u_step_m;
    let top = surface.z_m.iter().copied().filter(|z| z.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    // off-road cells become deep holes; a tire that needs them reports no contact
    let hole = surface.z_m.iter().copied().filter(|z| z.is_finite()).fold(f64::INFINITY, f64::min) - 100.0;
    let at = |r: usize, c: usize| {
        let v = v_min + c as f64 * v_step;
        let k = surface.v_m.partition_point(|&x| x < v - 1e-12).clamp(1, columns - 1);
        let (v0, v1) = (surface.v_m[k - 1], surface.v_m[k]);
        let w = if v1 > v0 { ((v - v0) / (v1 - v0)).clamp(0.0, 1.0) } else { 0.0 };
        let z = (1.0 - w) * surface.z_m[r * columns + k - 1] + w * surface.z_m[r * columns + k];
        if z.is_finite() { z } else { hole }
    };
    // Each cast uses a heightfield of just the cells under the footprint (rows within R along
    // u, columns within w/2 across, one cell of margin): casting onto the whole surface costs
    // ~1 ms a position, a window ~100 times less.
    let tire = Cylinder::new(0.5 * width_m, radius_m);
    // parry's cylinder axis is y: turn it to the lateral (z) axis
    let tire_rotation = Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2);
    let start_height = top + radius_m + 1.0;
    let options = ShapeCastOptions { max_time_of_impact: start_height - hole + radius_m, stop_at_penetration: true, ..Default::default() };
    let half_rows = (radius_m / surface.u_step_m).ceil() as usize + 1;
    let c_lo = (((lateral_m - 0.5 * width_m - v_min) / v_step).floor().max(0.0) as usize).saturating_sub(1);
    let c_hi = ((((lateral_m + 0.5 * width_m - v_min) / v_step).ceil() as usize) + 1).min(columns - 1);
    let c_hi = c_hi.max(c_lo + 1);
    let mut distance = Vec::new();
    let mut elevation = Vec::new();
    for r in 0..rows {
        let u = surface.u_start_m + r as f64 * surface.u_step_m;
        // the footprint must lie on the grid along u as well
        if u - radius_m < surface.u_start_m || u + radius_m > surface.u_start_m + length {
            continue;
        }
        let (r_lo, r_hi) = (r.saturating_sub(half_rows), (r + half_rows).min(rows - 1));
        // heights_zx: rows along parry z (lateral), columns along parry x (u)
        let heights = Array2::from_fn(c_hi - c_lo + 1, r_hi - r_lo + 1, |c, k| at(r_lo + k, c_lo + c));
        let (window_u, window_v) = ((r_hi - r_lo) as f64 * surface.u_step_m, (c_hi - c_lo) as f64 * v_step);
        let field = HeightField::new(heights, Vector::new(window_u, 1.0, window_v));
        let (u_mid, v_mid) = (
            surface.u_start_m + (r_lo as f64 + 0.5 * (r_hi - r_lo) as f64) * surface.u_step_m,
            v_min + (c_lo as f64 + 0.5 * (c_hi - c_lo) as f64) * v_step,
        );
        let pose = Pose::from_parts(Vector::new(u - u_mid, start_height, lateral_m - v_mid), tire_rotation);
        let hit = cast_shapes(&pose, Vector::new(0.0, -1.0, 0.0), &tire, &Pose::IDENTITY, Vector::ZERO, &field, options)
            .ok()
            .flatten()
            .ok_or(EnvelopeError::NoContact { u_m: u, v_m: lateral_m })?;
        let centre = start_height - hit.time_of_impact;
        if centre - radius_m < hole + 50.0 {
            return Err(EnvelopeError::NoContact { u_m: u, v_m: lateral_m });
        }
        distance.push(u);
        elevation.push(centre - radius_m);
    }
    Profile::new(distance, elevation).map_err(|e| EnvelopeError::Invalid(format!("the road is shorter than the tire: {e}")))
}

/// A surface made of one long section repeated across `width_m`: for enveloping a 2-D profile.
pub fn surface_of_profile(profile: &Profile, width_m: f64) -> CrgSurface {
    let step = profile.uniform_step_m().unwrap_or(profile.length_m() / (profile.len() - 1) as f64);
    let resampled = profile.resampled(step).unwrap_or_else(|_| profile.clone());
    let z = resampled.elevation_m.iter().flat_map(|&z| [z, z]).collect();
    CrgSurface {
        path: "profile".into(),
        u_start_m: resampled.distance_m[0],
        u_step_m: step,
        v_m: vec![-0.5 * width_m, 0.5 * width_m],
        z_m: z,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat road envelopes to itself; a step of height h is rounded: a rigid circle of radius
    /// R meets the step's edge at horizontal distance sqrt(2 R h - h^2) before it, where the
    /// effective road is `sqrt(R^2 - d^2) - R + h` for a distance `d` to the edge. Tolerance
    /// 1e-6 m for the flat road and 2 mm on the step (the 1 cm grid triangulates the edge).
    #[test]
    fn flat_road_and_step_envelope_analytically() {
        let step = 0.01;
        let flat = Profile::uniform(0.0, step, vec![0.1; 501]).unwrap();
        let e = envelope(&surface_of_profile(&flat, 0.4), 0.3, 0.2, 0.0).unwrap();
        assert!(e.elevation_m.iter().all(|z| (z - 0.1).abs() < 1e-6), "{:?}", &e.elevation_m[..5]);
        let h = 0.05;
        let stepped = Profile::uniform(0.0, step, (0..=500).map(|k| if k as f64 * step >= 2.5 { h } else { 0.0 }).collect()).unwrap();
        let r = 0.3;
        let e = envelope(&surface_of_profile(&stepped, 0.4), r, 0.2, 0.0).unwrap();
        for (&u, &z) in e.distance_m.iter().zip(&e.elevation_m) {
            let d = 2.5 - u;
            let want = if d <= 0.0 {
                h
            } else if d >= (2.0 * r * h - h * h).sqrt() {
                0.0
            } else {
                (r * r - d * d).sqrt() - r + h
            };
            assert!((z - want).abs() < 2e-3, "u {u}: {z} vs {want}");
        }
    }
}
