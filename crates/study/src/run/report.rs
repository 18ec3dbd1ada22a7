//! The study's report: Markdown tables of every result.

use super::*;

impl Report {
    /// The per-road results table in Markdown.
    pub fn markdown_table(&self) -> String {
        let mut s = String::from(
            "| road | length m | max error mm | RMS error mm | max filtered mm | max zero-hold mm | max sampled mm (filtered) | IRI true m/km | IRI recovered m/km | Gd(n0) true m^3 | Gd(n0) recovered m^3 | class true / recovered |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.roads {
            s.push_str(&format!(
                "| {} | {:.1} | {:.4} | {:.4} | {:.4} | {:.3} | {:.2e} ({:.1e}) | {:.4} | {:.4} | {:.3e} | {:.3e} | {} / {} |\n",
                r.name,
                r.length_m,
                r.max_error_mm,
                r.rms_error_mm,
                r.max_error_filtered_mm,
                r.max_error_zero_hold_mm,
                r.max_error_sampled_mm,
                r.max_error_sampled_filtered_mm,
                r.iri_true_m_per_km,
                r.iri_recovered_m_per_km,
                r.gd_n0_true_m3,
                r.gd_n0_recovered_m3,
                r.class_true,
                r.class_recovered
            ));
        }
        s
    }

    /// Section 6.2 cases and the accuracy study in Markdown.
    pub fn markdown_cases(&self) -> String {
        let mut s = String::new();
        if !self.cases.is_empty() {
            s.push_str(&format!(
                "## Section 6.2: test and recovery models in one integrator\n\n{}, rtol = atol = {} (velocities: atol x {} 1/s; the offline cases: atol x 1; macpherson-offline, the sampled formulation, records at rtol = atol = {} and recovers at that tolerance by Radau IIA collocation, one step per sample with its error estimate refining an interval to 4 and 16 steps), {}; errors unfiltered and after the {}th-order zero-phase high pass at {} Hz on both roads; roads relative to their first sample.\n\n\
                 | case | road | max mm | RMS mm | max filtered mm | RMS filtered mm | IRI true | IRI recovered | steps | RHS | Jacobians | LU setups | wall s | x real time |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
                self.config.method,
                self.config.rtol,
                self.config.velocity_atol_scale_per_s,
                roadrec_coupling::cosim::SAMPLED_INTEGRATION_TOLERANCE,
                if self.config.stop_at_samples { "stopping at every sample" } else { "free steps, outputs interpolated" },
                self.config.highpass_order,
                self.config.highpass_hz
            ));
            for c in &self.cases {
                let st = c.statistics;
                if let Some(f) = &c.failure {
                    s.push_str(&format!("| {} | {} | failed: {} |||||||||||| \n", c.case.name(), c.road, f.replace('|', "/")));
                    continue;
                }
                s.push_str(&format!(
                    "| {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {} | {} | {} | {} | {:.2} | {:.1} |\n",
                    c.case.name(),
                    c.road,
                    c.max_error_mm,
                    c.rms_error_mm,
                    c.max_error_filtered_mm,
                    c.rms_error_filtered_mm,
                    c.iri_true_m_per_km,
                    c.iri_recovered_m_per_km,
                    st.number_of_steps,
                    st.number_of_rhs_evaluations,
                    st.number_of_jacobian_evaluations,
                    st.number_of_linear_solver_setups,
                    c.wall_time_s,
                    c.real_time_factor
                ));
            }
            s.push('\n');
            for c in self.cases.iter().filter(|c| c.failure.is_none()) {
                let stem = format!("{}_{}", c.case.name(), c.road.replace(['/', ' '], "_"));
                s.push_str(&format!("![{stem}]({stem}_profile.png) "));
            }
            s.push_str("\n\n");
        }
        if !self.accuracy.is_empty() {
            s.push_str("## Integrator accuracy (work against precision)\n\nReference: BDF at rtol 1e-10, atol 1e-12; atol = rtol for every point (velocities: 100 atol).\n\n| method | rtol | max diff mm | steps | RHS | LU setups | wall s |\n|---|---|---|---|---|---|---|\n");
            for p in &self.accuracy {
                s.push_str(&format!(
                    "| {} | {:.0e} | {:.3e} | {} | {} | {} | {:.3} |\n",
                    p.method.name(),
                    p.rtol,
                    p.max_difference_mm,
                    p.statistics.number_of_steps,
                    p.statistics.number_of_rhs_evaluations,
                    p.statistics.number_of_linear_solver_setups,
                    p.wall_time_s
                ));
            }
            s.push_str("\n![work-precision](work_precision.png)\n\n");
            if !self.simulation_accuracy.is_empty() {
                s.push_str("The test model alone on the same road, where rapier's fixed-step integration applies too (it has no controller): sensor heights against the same BDF reference.\n\n| engine | rtol or step | max body diff mm | max wheel diff mm | steps | wall s |\n|---|---|---|---|---|---|\n");
                for p in &self.simulation_accuracy {
                    let setting = match (p.rtol, p.step_s) {
                        (Some(r), _) => format!("rtol {r:.0e}"),
                        (None, Some(h)) => format!("dt 1/{:.0} s", 1.0 / h),
                        _ => String::new(),
                    };
                    s.push_str(&format!(
                        "| {} | {setting} | {:.3e} | {:.3e} | {} | {:.3} |\n",
                        p.engine, p.max_body_difference_mm, p.max_wheel_difference_mm, p.steps, p.wall_time_s
                    ));
                }
                s.push_str("\n![work-precision, test model](work_precision_test_model.png)\n\n");
            }
        }
        if !self.noise.is_empty() {
            s.push_str("## Accelerometer noise and bias\n\nWhite Gaussian noise (per sample, held linearly) and a constant bias on both measured accelerations.\n\n| case | noise m/s^2 | bias m/s^2 | max mm | RMS mm | max filtered mm | RMS filtered mm |\n|---|---|---|---|---|---|---|\n");
            for p in &self.noise {
                s.push_str(&format!(
                    "| {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} |\n",
                    p.case.name(),
                    p.noise_rms_mps2,
                    p.bias_mps2,
                    p.max_error_mm,
                    p.rms_error_mm,
                    p.max_error_filtered_mm,
                    p.rms_error_filtered_mm
                ));
            }
            s.push('\n');
        }
        s
    }

    /// The real drives section in Markdown.
    pub fn markdown_drives(&self) -> String {
        let d = &self.drives;
        if d.points.is_empty() && d.riva.is_empty() {
            return String::new();
        }
        let mut s = String::from(
            "## Real drives\n\nThe thesis quarter car drives each road; its accelerations get seeded white noise and a bias on every sensor. \
             The controller uses the study's gains with body and wheel, and with the body alone gains tuned on the recording's acceleration misfit \
             (what `roadrec recover --sensors body --estimator controller` does without `--h-per-s`). The smoother estimates noise and road \
             intensity from the recording (innovation likelihood) and has no bias states; `kalman+bias` (rows with a bias) adds them (`--estimate-bias`). Errors in mm; filtered: the study's high pass on both roads; \
             \"in 2 sigma\": share of the raw error inside the smoother's band; IRI per 100 m, m/km, true / recovered.\n\n\
             | road | sensors | estimator | noise m/s^2 | bias m/s^2 | max | RMS | max filtered | RMS filtered | in 2 sigma | IRI true / recovered | s |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for p in &d.points {
            let iri: Vec<String> =
                p.iri_true_m_per_km.iter().zip(&p.iri_recovered_m_per_km).map(|(a, b)| format!("{a:.2}/{b:.2}")).collect();
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {} | {} | {:.2} |\n",
                p.road,
                p.sensors,
                p.estimator,
                p.noise_rms_mps2,
                p.bias_mps2,
                p.max_error_mm,
                p.rms_error_mm,
                p.max_error_filtered_mm,
                p.rms_error_filtered_mm,
                p.within_2sigma_fraction.map_or("-".to_string(), |f| format!("{:.1} %", 100.0 * f)),
                iri.join(" "),
                p.time_s
            ));
        }
        let mut names: Vec<&str> = d.points.iter().map(|p| p.road.as_str()).collect();
        names.dedup();
        for name in names {
            let stem = name.replace(['/', ' '], "_");
            s.push_str(&format!("\n![{name}: error against noise](drives_{stem}.png)\n"));
        }
        if !d.riva.is_empty() {
            let (rms, max, r, t) = crate::drives::RIVA_OWN;
            s.push_str(&format!(
                "\n### RIVA's case\n\nasmusskar/RIVA's synthetic events (`data/riva/`, Apache-2.0): golden car, 1000 Hz, body acceleration only, \
                 recovered with the same model. RIVA's own inversion (PID gains by Nelder-Mead, GNU Octave): RMS {rms} mm, max {max} mm, \
                 correlation {r}, {t} s.\n\n| estimator | RMS mm | max mm | correlation | s |\n|---|---|---|---|---|\n"
            ));
            for p in &d.riva {
                s.push_str(&format!(
                    "| {} | {:.4} | {:.4} | {:.6} | {:.3} |\n",
                    p.estimator, p.rms_error_mm, p.max_error_mm, p.correlation, p.time_s
                ));
            }
            s.push_str("\n![RIVA's case with the 2-sigma band](riva_band.png)\n\n");
        }
        s
    }

    /// The whole report in Markdown.
    pub fn markdown(&self) -> String {
        let c = &self.config;
        let mut s = format!(
            "# roadrec study: linear recovery (thesis section 6.2.1)\n\n\
             Linear quarter car of thesis Table 4.1 as both test and recovery model; G = {} 1/s, H = [{:.4e}, {:.4e}] 1/s; \
             {} m/s, {} Hz. The test model's accelerations are exact for the road held linearly between samples; the recovery \
             holds the accelerations linearly too (`docs/conventions.md`); \"max zero-hold\" holds them constant instead, and \"max sampled\" \
             is the sampled recovery, which holds the road linearly and solves each sample at its sample time (the accelerations \
             never interpolated). Filtered errors: 9th-order zero-phase Butterworth high pass at {} Hz on both roads.\n\n",
            c.g_per_s, c.h_per_s[0], c.h_per_s[1], c.speed_mps, c.rate_hz, c.highpass_hz
        );
        s.push_str(&self.markdown_table());
        s.push_str("\n## Recovery system (eq. 4.9)\n\nPoles, rad/s:\n\n");
        for (re, im) in &self.poles {
            s.push_str(&format!("- {re:+.6e} {im:+.6e}i\n"));
        }
        s.push_str(&format!(
            "\n|T(j 2 pi 0.015 Hz)| = {:.8} ({:+.3e} dB). The thesis reports 1.0011 (0.01 dB) at this frequency; the number above comes from the transfer function of eq. 4.9 in series with the test model.\n\n",
            self.magnitude_at_0_015_hz,
            20.0 * self.magnitude_at_0_015_hz.log10()
        ));
        s.push_str("![Bode](bode.png)\n\n## Roads\n\n");
        for r in &self.roads {
            let stem = r.name.replace(['/', ' '], "_");
            s.push_str(&format!("### {}\n\n![profile]({stem}_profile.png)\n![psd]({stem}_psd.png)\n\n", r.name));
        }
        s.push_str(&self.markdown_cases());
        s.push_str(&self.markdown_drives());
        if !self.knowing.recovery.is_empty() || !self.knowing.identification.is_empty() {
            s.push_str(&self.knowing.markdown());
        }
        s.push_str(&format!("Wall time {:.2} s.\n", self.wall_time_s));
        s
    }
}
