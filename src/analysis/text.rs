//! The text report of `usm analyze`: the header, the verdict block, the
//! figures and the harmonics table.

use std::fmt::Write;

use super::{HarmonicReport, Report, SpectralComponent};

impl Report {
    /// The text report: the verdict block first, then the figures.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        self.write_header(&mut s);
        self.write_verdict(&mut s);
        self.write_figures(&mut s);
        self.write_harmonics_table(&mut s);
        s
    }

    /// The file, its status, the window and the notes on it.
    fn write_header(&self, s: &mut String) {
        let _ = writeln!(
            s,
            "usm analyze: {} ({}), {:.4} .. {:.4} ms, {} periods of {:.1} Hz",
            self.file,
            self.status,
            self.from_s * 1e3,
            self.to_s * 1e3,
            self.periods,
            self.excitation_frequency_hz
        );
        if let Some(f) = self.operating_peak_hz {
            let _ = writeln!(s, "operating mode peaks at {:.2} Hz", f);
        }
        if let Some(t) = &self.truncated {
            let _ = writeln!(s, "truncated: {t}");
        }
        for n in &self.notes {
            let _ = writeln!(s, "note: {n}");
        }
    }

    fn write_verdict(&self, s: &mut String) {
        let _ = writeln!(s, "verdict");
        self.write_beating(s);
        self.write_growing_harmonics(s);
        self.write_growth_ledger(s);
        self.write_driven_harmonics(s);
        self.write_side_bands(s);
        self.write_squeal(s);
        self.write_settling(s);
    }

    fn write_beating(&self, s: &mut String) {
        let b = &self.beating;
        let _ = writeln!(
            s,
            "  beating            {} (modulation depth {:.3}{}{})",
            b.verdict,
            b.modulation_depth,
            b.beat_frequency_hz
                .map(|f| format!(", beat {:.3} kHz", f * 1e-3))
                .unwrap_or_default(),
            b.beat_rate_1_s
                .map(|r| format!(", beat amplitude rate {r:.0} 1/s"))
                .unwrap_or_default()
        );
    }

    /// The four non-driven harmonics that became largest.
    fn write_growing_harmonics(&self, s: &mut String) {
        let mut growing: Vec<&HarmonicReport> = self
            .harmonics
            .iter()
            .filter(|h| h.grows && !h.driven)
            .collect();
        // The largest they became first: those are the ones that matter to
        // the motor (a pair that stopped it has decayed again by the end).
        growing.sort_by(|a, b| b.max_m.total_cmp(&a.max_m));
        if growing.is_empty() {
            let _ = writeln!(s, "  growing harmonics  none");
        }
        for h in growing.iter().take(4) {
            let _ = writeln!(
                s,
                "  growing harmonic   {} {}: {:.0} 1/s{}, {:.3e} -> {:.3e} m{}",
                h.body,
                h.harmonic,
                h.growth_rate_1_s.unwrap_or(f64::NAN),
                h.frequency_hz
                    .map(|f| format!(" at {:.2} kHz", f * 1e-3))
                    .unwrap_or_default(),
                h.first_m,
                h.last_m,
                match h.exceeds_at_s {
                    Some(t) => format!(
                        ", above {:.0} % of the operating amplitude from {:.4} ms",
                        100.0 * self.exceed_fraction,
                        t * 1e3
                    ),
                    None => format!(
                        ", below {:.0} % of the operating amplitude",
                        100.0 * self.exceed_fraction
                    ),
                }
            );
        }
        if growing.len() > 4 {
            let _ = writeln!(
                s,
                "  growing harmonics  {} more (table below)",
                growing.len() - 4
            );
        }
    }

    fn write_growth_ledger(&self, s: &mut String) {
        for l in self.growth_ledger.iter().take(4) {
            let _ = writeln!(
                s,
                "  growth ledger      harmonic {} (stator + rotor), {:.4}..{:.4} ms: normal elastic {:+.0} 1/s, normal viscous {:+.0}, tangential {:+.0}, damping {:+.0}; sum {:+.0}, energy rate {:+.0} (closes to {:.1e})",
                l.harmonic,
                l.from_s * 1e3,
                l.to_s * 1e3,
                l.normal_elastic_1_s,
                l.normal_viscous_1_s,
                l.tangential_1_s,
                l.damping_1_s,
                l.normal_elastic_1_s + l.normal_viscous_1_s + l.tangential_1_s + l.damping_1_s,
                l.energy_rate_1_s,
                l.closure
            );
        }
    }

    fn write_driven_harmonics(&self, s: &mut String) {
        let driven = self
            .harmonics
            .iter()
            .filter(|h| h.grows && h.driven)
            .count();
        if driven > 0 {
            let _ = writeln!(
                s,
                "  driven harmonics   {driven} of the operating wave's family rise too (its forced response building up; table below)"
            );
        }
    }

    fn write_side_bands(&self, s: &mut String) {
        write_components(s, "side band", "side bands", &self.side_bands, |c| {
            let k = c.beat_order.unwrap_or(0);
            format!(
                "{:.3} kHz = {} x drive {} {} x beat, {:.1} dB ({})",
                c.frequency_hz * 1e-3,
                c.drive_order,
                if k < 0 { "-" } else { "+" },
                k.abs(),
                c.level_db,
                component_sources(c)
            )
        });
    }

    fn write_squeal(&self, s: &mut String) {
        if self.squeal.is_empty() {
            let _ = writeln!(s, "  squeal             none");
        } else {
            write_components(s, "squeal", "components", &self.squeal, |c| {
                format!(
                    "{:.3} kHz at {:.1} dB ({})",
                    c.frequency_hz * 1e-3,
                    c.level_db,
                    component_sources(c)
                )
            });
        }
    }

    fn write_settling(&self, s: &mut String) {
        for st in &self.settling {
            let _ = writeln!(
                s,
                "  settled            {}: {}",
                st.quantity,
                match st.from_s {
                    Some(t) => format!("yes, from {:.4} ms (spread {:.1e})", t * 1e3, st.spread),
                    None => "no".to_string(),
                }
            );
        }
    }

    /// Speed, torque, powers and both electrodes.
    fn write_figures(&self, s: &mut String) {
        let _ = writeln!(s, "figures");
        let _ = writeln!(
            s,
            "  speed              {:.3} rpm (std {:.3})",
            self.mean_speed_rpm, self.speed_std_rpm
        );
        let _ = writeln!(
            s,
            "  torque             {:.5} N m (std {:.5})",
            self.mean_torque_nm, self.torque_std_nm
        );
        let _ = writeln!(
            s,
            "  input power        {:.4} W active, {:.4} var reactive (2.109), {:.4} var fundamental (2.111)",
            self.input_power_w, self.reactive_power_var, self.fundamental_reactive_power_var
        );
        let _ = writeln!(
            s,
            "  output power       {:.4} W, efficiency {:.4}",
            self.output_power_w, self.efficiency
        );
        for e in &self.electrodes {
            let _ = writeln!(
                s,
                "  electrode {}        |V1| {:.2} V, |I1| {:.4} A, admittance {:.4e} S at {:.2} deg, current phase {:.2} deg",
                e.name,
                e.voltage_amplitude_v,
                e.current_amplitude_a,
                e.admittance_s,
                e.admittance_phase_deg,
                e.current_phase_deg
            );
        }
        let _ = writeln!(
            s,
            "  current phase deviation {:.3} deg (4.11)",
            self.current_phase_deviation_deg
        );
    }

    /// Every harmonic's amplitude per period and window rate.
    fn write_harmonics_table(&self, s: &mut String) {
        // The beat's side peaks are printed once, as the side bands of the
        // verdict (the report keeps them in `beating.side_peaks`).
        let _ = writeln!(
            s,
            "harmonics (amplitude per period: first, last, max; window rate)"
        );
        for h in &self.harmonics {
            let _ = writeln!(
                s,
                "  {:6} {:2}  {:10.3e} {:10.3e} {:10.3e}  {:9.0} 1/s{}",
                h.body,
                h.harmonic,
                h.first_m,
                h.last_m,
                h.max_m,
                h.rate_1_s,
                if h.body == "stator" && h.harmonic == self.operating_harmonic {
                    "  (operating)"
                } else {
                    ""
                }
            );
        }
    }
}

/// The signals a component appears in, strongest first.
fn component_sources(c: &SpectralComponent) -> String {
    c.sources.join(", ")
}

/// The first six of `components`, one verdict line each under `label`,
/// then how many `plural` there are in all when there are more.
fn write_components(
    s: &mut String,
    label: &str,
    plural: &str,
    components: &[SpectralComponent],
    line: impl Fn(&SpectralComponent) -> String,
) {
    for c in components.iter().take(6) {
        let _ = writeln!(s, "  {label:<19}{}", line(c));
    }
    if components.len() > 6 {
        let _ = writeln!(s, "  {label:<19}... {} {plural} in all", components.len());
    }
}
