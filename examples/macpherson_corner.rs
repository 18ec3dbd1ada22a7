//! The MacPherson corner from `models/macpherson.urdf`: assembly of its closed loops, static
//! equilibrium, the kinematics over +-50 mm of wheel travel (camber, toe, track change, motion
//! ratios) and the modes of its linearisation about equilibrium.
//!
//! `cargo run --release --example macpherson_corner`

use roadrec::linear::modal::modes;
use roadrec::multibody::kinematics::{static_report, sweep};
use roadrec::multibody::statics::{Problem, linearise};
use roadrec::multibody::{Mechanism, models, parse};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let description = parse(models::MACPHERSON, "models/macpherson.urdf")?;
    let corner = Mechanism::assemble(&description)?;
    let (report, solution) = static_report(&corner)?;
    println!(
        "equilibrium after {} Newton iterations: body CoM z {:.4} m, wheel centre z {:.4} m, tire {:.1} N",
        report.iterations, report.body_com_z_m, report.wheel_centre_z_m, report.tire_force_n
    );
    let travels: Vec<f64> = (-5..=5).map(|k| 0.01 * f64::from(k)).collect();
    let kinematics = sweep(&corner, &travels, 0.3)?;
    println!("motion ratios: spring {:.4}, damper {:.4}", kinematics.motion_ratio_spring, kinematics.motion_ratio_damper);
    for p in &kinematics.points {
        println!(
            "  travel {:+.3} m: camber {:+.3} deg, toe {:+.3} deg, track change {:+.5} m",
            p.wheel_travel_m, p.camber_deg, p.toe_deg, p.track_change_m
        );
    }
    let linear = linearise(&corner, &Problem::default(), &solution)?;
    let modes = modes(&linear.state_matrix)?;
    for mode in &modes {
        println!("mode {:>9.4} Hz, damping ratio {:.4}", mode.frequency_hz, mode.damping_ratio);
    }
    // the body (ride) mode of a passenger-car corner lies near 1 Hz
    if !modes.first().is_some_and(|m| (0.5..1.5).contains(&m.frequency_hz)) {
        return Err("the slowest mode is not a ride mode near 1 Hz".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn runs() {
        super::main().unwrap();
    }
}
