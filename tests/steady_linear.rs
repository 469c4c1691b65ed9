//! Rotor lifted off: the steady state is the linear forced response of the
//! stator, which in the laboratory frame has the closed form
//! `(K - Omega^2 M + i Omega D) Q = f_A V_A + f_B V_B` with the phasors
//! `V_A = -i V_a` (`V_a sin Omega t`), `V_B = V_b e^{i dphi}`
//! (`V_b cos(Omega t + dphi)`), and the electrode current
//! `I = i Omega (C V + f . Q)` (full ring: divided by the ring fraction).

use crate::steady_common;

use nalgebra::{Complex, DMatrix, DVector};
use steady_common::*;
use usm::model::FourierBasis;
use usm::steady::{SteadyOptions, SteadySolver};

#[test]
fn lifted_rotor_matches_the_closed_form_forced_response() {
    let model = operation_model();
    let options = SteadyOptions {
        lifted_rotor: true,
        ..SteadyOptions::default()
    };
    let mut solver = SteadySolver::new(&model, options).unwrap();
    for (f_hz, phase_deg) in [(41e3, 0.0), (38.9e3, 0.0), (40e3, 180.0)] {
        let mut op = point(&model, f_hz, 0.0);
        op.phase_deg = phase_deg;
        let st = solver.solve(&op, None).unwrap();
        let r = &st.report;

        let w = 2.0 * std::f64::consts::PI * f_hz;
        let m = &model.stator_matrices;
        let n = m.mass.nrows();
        let a = DMatrix::from_fn(n, n, |i, j| {
            Complex::new(
                m.stiffness[(i, j)] - w * w * m.mass[(i, j)],
                w * m.damping[(i, j)],
            )
        });
        let dphi = phase_deg.to_radians();
        let va = Complex::new(0.0, -op.voltage_a_v);
        let vb = Complex::from_polar(op.voltage_b_v, dphi);
        let pz = &model.piezo;
        let f = DVector::from_fn(n, |i, _| va * pz.forcing_a[i] + vb * pz.forcing_b[i]);
        let q = a.lu().solve(&f).unwrap();
        let nw = model.geometry.n_waves;
        let amp = q[FourierBasis::cos_index(nw)].norm();
        // A pure travelling wave: equal cos and sin amplitudes.
        assert!(rel(amp, q[FourierBasis::sin_index(nw)].norm()) < 1e-12);
        let frac = model.geometry.ring_fraction;
        let iw = Complex::new(0.0, w);
        let cap = &pz.capacitance_f;
        let motional = |fv: &DVector<f64>| -> Complex<f64> { (0..n).map(|i| q[i] * fv[i]).sum() };
        let ia = iw * (va * cap[0][0] + vb * cap[0][1] + motional(&pz.forcing_a)) / frac;
        let ib = iw * (va * cap[1][0] + vb * cap[1][1] + motional(&pz.forcing_b)) / frac;
        let p_active = 0.5 * ((va * ia.conj()).re + (vb * ib.conj()).re);
        let lead = |i: Complex<f64>, v: Complex<f64>| {
            let d = (i.arg() - v.arg()).to_degrees().rem_euclid(360.0);
            if d > 180.0 {
                d - 360.0
            } else {
                d
            }
        };

        let tol = 1e-9;
        assert!(
            rel(r.operating_amplitude_m, amp) < tol,
            "{f_hz}: amplitude {} vs {amp}",
            r.operating_amplitude_m
        );
        assert!(
            rel(r.current_a.amplitude_a, ia.norm()) < tol,
            "{f_hz}: |I_A| {} vs {}",
            r.current_a.amplitude_a,
            ia.norm()
        );
        assert!(rel(r.current_b.amplitude_a, ib.norm()) < tol);
        assert!(
            (r.current_a.phase_deg - lead(ia, va)).abs() < 1e-7,
            "{f_hz}: phase {} vs {}",
            r.current_a.phase_deg,
            lead(ia, va)
        );
        assert!((r.current_b.phase_deg - lead(ib, vb)).abs() < 1e-7);
        assert!(
            rel(r.active_power_w, p_active) < tol,
            "{f_hz}: P {} vs {p_active}",
            r.active_power_w
        );
        // Without contact the input feeds the stator damping only.
        assert!(rel(r.stator_damping_loss_w, p_active) < tol);
        // Other harmonics are not forced.
        for h in &r.stator_harmonics {
            if h.harmonic != nw {
                assert!(
                    h.amplitude_m <= 1e-12 * amp,
                    "harmonic {} = {}",
                    h.harmonic,
                    h.amplitude_m
                );
            }
        }
    }
}
