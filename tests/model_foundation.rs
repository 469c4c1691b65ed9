//! Foundation: matrices, eigenfrequencies, piezo coupling, calibration, static preload.
//! Every expected value is a closed form computed here from the parameters.

use std::f64::consts::PI;

use nalgebra::DVector;
use usm::model::{modes, FourierBasis, Model};
use usm::scenario::{ElectrodeShape, Scenario};

fn usr60() -> Model {
    Model::build(&Scenario::preset("usr60").unwrap()).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Deterministic pseudo-random numbers in [-1, 1].
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// Closed-form Rayleigh beam on a foundation: omega^2 = (D k^4 + k_f) / (m + I k^2).
fn beam_hz(d: f64, kf: f64, m: f64, i: f64, k: f64) -> f64 {
    ((d * k.powi(4) + kf) / (m + i * k * k)).sqrt() / (2.0 * PI)
}

/// Section properties recomputed from the raw parameters (independent of the model code).
struct Sections {
    ms: f64,
    is: f64,
    ds: f64,
    dpiezo: f64,
    ks: f64,
    mr: f64,
    ir: f64,
    dr: f64,
    kr: f64,
    kn: f64,
    length: f64,
    s: f64,
}

fn sections(model: &Model) -> Sections {
    let (p, _) = model.scenario.motor_parameters().unwrap();
    let h = p.stator_height_m + p.piezo_height_m;
    let e_s = model
        .calibration
        .map_or(p.stator_youngs_modulus_pa, |c| c.youngs_modulus_after_pa);
    // Substrate [-H/2 + h_p, H/2], piezo [-H/2, -H/2 + h_p], both rho = 8000 in the preset.
    let is = p.stator_density_kg_m3 * ((h / 2.0).powi(3) - (-h / 2.0 + p.piezo_height_m).powi(3))
        / 3.0
        + p.piezo_density_kg_m3 * ((-h / 2.0 + p.piezo_height_m).powi(3) + (h / 2.0).powi(3)) / 3.0;
    let zm = -p.stator_height_m / 2.0;
    let hr = p.rotor_height_m;
    let ir = p.rotor_density_kg_m3 * hr.powi(3) / 12.0
        + p.layer_density_kg_m3 * ((hr / 2.0 + p.layer_height_m).powi(3) - (hr / 2.0).powi(3))
            / 3.0;
    let nu = p.layer_poisson_ratio;
    Sections {
        ms: p.stator_density_kg_m3 * p.stator_height_m + p.piezo_density_kg_m3 * p.piezo_height_m,
        is,
        ds: e_s * h.powi(3) / 12.0,
        dpiezo: -(p.piezo_h31_n_c.powi(2) / p.piezo_beta33_m_f) * p.piezo_height_m * zm * zm,
        ks: p.stator_foundation_stiffness_n_m3,
        mr: p.rotor_density_kg_m3 * hr + p.layer_density_kg_m3 * p.layer_height_m,
        ir,
        dr: p.rotor_youngs_modulus_pa * hr.powi(3) / 12.0,
        kr: p.rotor_foundation_stiffness_n_m3,
        // Bulk layer in series with the rough interface, p / sigma* at the
        // nominal full-contact pressure.
        kn: 1.0
            / (p.layer_height_m * (1.0 + nu) * (1.0 - 2.0 * nu)
                / (p.layer_youngs_modulus_pa * (1.0 - nu))
                + p.interface_roughness_m
                    / (model.scenario.preload.force_n
                        / (2.0 * PI * p.contact_radius_m * p.strip_width_m))),
        length: model.geometry.model_length_m,
        s: p.strip_width_m,
    }
}

#[test]
fn free_stator_and_rotor_frequencies_match_closed_form_for_every_m() {
    let model = usr60();
    let sec = sections(&model);
    let tables = modes::mode_tables(&model).unwrap();
    assert_eq!(tables.free_stator.len(), 16);
    assert_eq!(tables.free_rotor.len(), 16);
    for row in &tables.free_stator {
        let k = 2.0 * PI * row.m as f64 / sec.length;
        let want = beam_hz(sec.ds + sec.dpiezo, sec.ks, sec.ms, sec.is, k);
        assert!(
            rel(row.frequency_hz, want) < 1e-10,
            "stator m={}: {} vs {want}",
            row.m,
            row.frequency_hz
        );
        assert!(
            row.split_hz.abs() < 1e-9 * want,
            "uniform stator: degenerate pair"
        );
    }
    for row in &tables.free_rotor {
        let k = 2.0 * PI * row.m as f64 / sec.length;
        let want = beam_hz(sec.dr, sec.kr, sec.mr, sec.ir, k);
        assert!(
            rel(row.frequency_hz, want) < 1e-10,
            "rotor m={}: {} vs {want}",
            row.m,
            row.frequency_hz
        );
    }
    // Travelling-wave excitation frequency, seed eq. (3.5).
    let op = tables.operating_mode_hz;
    for row in tables.free_stator.iter().filter(|r| r.m > 0) {
        let want = 3.0 / row.m as f64 * row.frequency_hz;
        assert!(rel(row.travelling_excitation_hz.unwrap(), want) < 1e-14);
        assert!(rel(row.travelling_ratio.unwrap(), want / op) < 1e-14);
    }
}

/// A backward-stable symmetric eigensolver errs by ~ c eps |A| in the
/// eigenvalue: relative to a mode f that is (f_max / f)^2 eps c, halved for f.
fn eigen_tol(f: f64, f_max: f64) -> f64 {
    1e-9 + 0.5 * 1e-14 * (f_max / f).powi(2)
}

#[test]
fn coupled_frequencies_match_two_by_two_closed_form() {
    let model = usr60();
    let sec = sections(&model);
    let tables = modes::mode_tables(&model).unwrap();
    let f_max = tables
        .coupled_upper
        .iter()
        .chain(&tables.stuck_upper)
        .map(|r| r.frequency_hz)
        .fold(0.0, f64::max);
    for (lo, hi) in tables.coupled_lower.iter().zip(&tables.coupled_upper) {
        let k = 2.0 * PI * lo.m as f64 / sec.length;
        // Per unit area: [[Ks + kN, -kN], [-kN, Kr + kN]] against diag(Ms, Mr).
        let a = sec.ds + sec.dpiezo;
        let ks = a * k.powi(4) + sec.ks + sec.kn;
        let kr = sec.dr * k.powi(4) + sec.kr + sec.kn;
        let ms = sec.ms + sec.is * k * k;
        let mr = sec.mr + sec.ir * k * k;
        let (tr, det) = (ks / ms + kr / mr, (ks * kr - sec.kn * sec.kn) / (ms * mr));
        let disc = (tr * tr / 4.0 - det).sqrt();
        // Stable roots: the lower eigenvalue as det / upper (no cancellation).
        let upper = tr / 2.0 + disc;
        let w1 = (det / upper).sqrt() / (2.0 * PI);
        let w2 = upper.sqrt() / (2.0 * PI);
        assert!(
            rel(lo.frequency_hz, w1) < 1e-9,
            "m={} lower {} vs {w1}",
            lo.m,
            lo.frequency_hz
        );
        assert!(
            rel(hi.frequency_hz, w2) < 1e-9,
            "m={} upper {} vs {w2}",
            hi.m,
            hi.frequency_hz
        );
    }
    // Stuck layer: the shear layer adds k_T (a w_s' + b w_r')^2 per area.
    let (p, _) = model.scenario.motor_parameters().unwrap();
    let nu = p.layer_poisson_ratio;
    let kt = p.layer_youngs_modulus_pa / (2.0 * (1.0 + nu)) / p.layer_height_m;
    let a = (p.stator_height_m + p.piezo_height_m) / 2.0;
    let b = p.layer_height_m + p.rotor_height_m / 2.0;
    for (lo, hi) in tables.stuck_lower.iter().zip(&tables.stuck_upper) {
        let k = 2.0 * PI * lo.m as f64 / sec.length;
        let ks = (sec.ds + sec.dpiezo) * k.powi(4) + sec.ks + sec.kn + kt * a * a * k * k;
        let kr = sec.dr * k.powi(4) + sec.kr + sec.kn + kt * b * b * k * k;
        let kc = -sec.kn + kt * a * b * k * k;
        let ms = sec.ms + sec.is * k * k;
        let mr = sec.mr + sec.ir * k * k;
        let (tr, det) = (ks / ms + kr / mr, (ks * kr - kc * kc) / (ms * mr));
        let disc = (tr * tr / 4.0 - det).sqrt();
        // Stable roots: the lower eigenvalue as det / upper (no cancellation).
        let upper = tr / 2.0 + disc;
        let w1 = (det / upper).sqrt() / (2.0 * PI);
        let w2 = upper.sqrt() / (2.0 * PI);
        assert!(
            rel(lo.frequency_hz, w1) < eigen_tol(w1, f_max),
            "stuck m={} lower {} vs {w1}",
            lo.m,
            lo.frequency_hz
        );
        assert!(
            rel(hi.frequency_hz, w2) < eigen_tol(w2, f_max),
            "stuck m={} upper {} vs {w2}",
            hi.m,
            hi.frequency_hz
        );
    }
    // The reference resonance against the preload: tests/model_interface.rs.
}

#[test]
fn mass_and_stiffness_reproduce_field_energies_by_quadrature() {
    for shape in [ElectrodeShape::Sinusoidal, ElectrodeShape::Segmented] {
        let mut sc = Scenario::preset("usr60").unwrap();
        if shape == ElectrodeShape::Segmented {
            sc.model.n_waves = 9;
            sc.model.harmonics = 20;
        }
        sc.model.electrode_shape = shape;
        let model = Model::build(&sc).unwrap();
        let sec = sections(&model);
        let basis = &model.stator_basis;
        let n = basis.dim();
        let mut seed = 7u64;
        let q = DVector::from_iterator(n, (0..n).map(|_| 1e-6 * lcg(&mut seed)));
        let qd = DVector::from_iterator(n, (0..n).map(|_| 0.2 * lcg(&mut seed)));
        // Field energies: the periodic parts by the rectangle rule on a grid
        // finer than the highest harmonic (exact for trig polynomials); the
        // electrode correction by Gauss-Legendre over each covered interval.
        let points = 4096;
        let dx = sec.length / points as f64;
        let (mut kinetic, mut strain) = (0.0, 0.0);
        for i in 0..points {
            let x = i as f64 * dx;
            let w = basis.eval(q.as_slice(), x);
            let v = basis.eval(qd.as_slice(), x);
            kinetic += 0.5 * sec.s * (sec.ms * v.value.powi(2) + sec.is * v.d1.powi(2)) * dx;
            strain += 0.5 * sec.s * (sec.ds * w.d2.powi(2) + sec.ks * w.value.powi(2)) * dx;
        }
        let intervals = match shape {
            ElectrodeShape::Sinusoidal => vec![(0.0, sec.length)],
            ElectrodeShape::Segmented => {
                let mut v = model.piezo.profile_a.covered_intervals(basis);
                v.extend(model.piezo.profile_b.covered_intervals(basis));
                v
            }
        };
        let rule = usm::model::quadrature::gauss_legendre(20);
        for (a, b) in intervals {
            let curvature2 = |x: f64| basis.eval(q.as_slice(), x).d2.powi(2);
            strain += 0.5
                * sec.s
                * sec.dpiezo
                * usm::model::quadrature::integrate(curvature2, a, b, 64, &rule);
        }
        let m = &model.stator_matrices;
        let t_matrix = 0.5 * qd.dot(&(&m.mass * &qd));
        let u_matrix = 0.5 * q.dot(&(&m.stiffness * &q));
        assert!(
            rel(t_matrix, kinetic) < 1e-12,
            "{shape:?} kinetic {t_matrix} vs {kinetic}"
        );
        assert!(
            rel(u_matrix, strain) < 1e-12,
            "{shape:?} strain {u_matrix} vs {strain}"
        );
    }
}

#[test]
fn rotor_matrices_reproduce_field_energies() {
    let model = usr60();
    let sec = sections(&model);
    let basis = &model.rotor_basis;
    let n = basis.dim();
    let mut seed = 11u64;
    let q = DVector::from_iterator(n, (0..n).map(|_| 1e-6 * lcg(&mut seed)));
    let qd = DVector::from_iterator(n, (0..n).map(|_| 0.1 * lcg(&mut seed)));
    let points = 4096;
    let dx = sec.length / points as f64;
    let (mut t, mut u, mut r) = (0.0, 0.0, 0.0);
    let (p, _) = model.scenario.motor_parameters().unwrap();
    for i in 0..points {
        let x = i as f64 * dx;
        let w = basis.eval(q.as_slice(), x);
        let v = basis.eval(qd.as_slice(), x);
        t += 0.5 * sec.s * (sec.mr * v.value.powi(2) + sec.ir * v.d1.powi(2)) * dx;
        u += 0.5 * sec.s * (sec.dr * w.d2.powi(2) + sec.kr * w.value.powi(2)) * dx;
        r += 0.5 * sec.s * p.rotor_foundation_damping_ns_m3 * v.value.powi(2) * dx;
    }
    let m = &model.rotor_matrices;
    assert!(rel(0.5 * qd.dot(&(&m.mass * &qd)), t) < 1e-12);
    assert!(rel(0.5 * q.dot(&(&m.stiffness * &q)), u) < 1e-12);
    assert!(rel(0.5 * qd.dot(&(&m.damping * &qd)), r) < 1e-12);
}

#[test]
fn clamped_capacitance_and_piezo_correction_closed_forms() {
    let model = usr60();
    let (p, _) = model.scenario.motor_parameters().unwrap();
    let eps = 1.0 / p.piezo_beta33_m_f;
    // Sinusoidal shape: integral of sin^2 over L is L/2, the effective electrode area s L / 2.
    let area = p.strip_width_m * model.geometry.model_length_m / 2.0;
    let c0 = eps * area / p.piezo_height_m;
    assert!(rel(model.piezo.capacitance_f[0][0], c0) < 1e-12);
    assert!(rel(model.piezo.capacitance_f[1][1], c0) < 1e-12);
    assert!(model.piezo.capacitance_f[0][1].abs() < 1e-15 * c0);
    let zm = -p.stator_height_m / 2.0;
    let corr = -(p.piezo_h31_n_c.powi(2) / p.piezo_beta33_m_f) * p.piezo_height_m * zm * zm;
    assert!(rel(model.piezo.bending_correction_n_m, corr) < 1e-14);
    assert!(
        rel(
            model.piezo.coupling_c_m,
            p.piezo_h31_n_c * zm / p.piezo_beta33_m_f
        ) < 1e-14
    );

    // Segmented USR60 electrodes on the full ring: four wavelengths each.
    let mut sc = Scenario::preset("usr60").unwrap();
    sc.model.n_waves = 9;
    sc.model.electrode_shape = ElectrodeShape::Segmented;
    let full = Model::build(&sc).unwrap();
    let c_seg = eps * p.strip_width_m * 4.0 * full.geometry.wavelength_m / p.piezo_height_m;
    assert!(rel(full.piezo.capacitance_f[0][0], c_seg) < 1e-12);
    assert!(rel(full.piezo.capacitance_f[1][1], c_seg) < 1e-12);
    assert_eq!(full.piezo.capacitance_f[0][1], 0.0);
    // Fundamental content of a square wave over 4 of 9 wavelengths: (4/pi) (4/9) of the sinusoid's.
    let i = FourierBasis::sin_index(9);
    let k = 2.0 * PI / full.geometry.wavelength_m;
    let sinusoid =
        full.piezo.coupling_c_m * p.strip_width_m * (-k * k) * full.geometry.model_length_m / 2.0;
    let want = 4.0 / PI * 4.0 / 9.0 * sinusoid;
    assert!(
        rel(full.piezo.forcing_a[i], want) < 1e-10,
        "{} vs {want}",
        full.piezo.forcing_a[i]
    );
}

#[test]
fn open_circuit_restores_constant_d_stiffness_antiresonance() {
    // Open electrode A: Q = C0 V + f.q = 0 adds f f^T / C0 to the stiffness.
    let model = usr60();
    let sec = sections(&model);
    let f = &model.piezo.forcing_a;
    let c0 = model.piezo.capacitance_f[0][0];
    let k_open = &model.stator_matrices.stiffness + f * f.transpose() / c0;
    let (vals, shapes) = modes::generalized_eigen(&k_open, &model.stator_matrices.mass).unwrap();
    let i = FourierBasis::sin_index(3);
    let col = (0..vals.len())
        .max_by(|&a, &b| shapes[(i, a)].abs().total_cmp(&shapes[(i, b)].abs()))
        .unwrap();
    let f_open = vals[col].sqrt() / (2.0 * PI);
    let k = 2.0 * PI / model.geometry.wavelength_m;
    let want = beam_hz(sec.ds, sec.ks, sec.ms, sec.is, k);
    assert!(rel(f_open, want) < 1e-10, "{f_open} vs {want}");
    // Measured: resonance 38.7 kHz, antiresonance 38.9 kHz (seed Fig. 4.4), each
    // read to 0.1 kHz, so the split is 200 +- 100 Hz.
    let split = f_open - model.operating_mode_hz();
    assert!(
        (split - 200.0).abs() < 100.0,
        "resonance/antiresonance split {split} Hz"
    );
}

#[test]
fn calibration_places_operating_mode() {
    let model = usr60();
    assert!(rel(model.operating_mode_hz(), 38_700.0) < 1e-9);
    let tables = modes::mode_tables(&model).unwrap();
    assert!(rel(tables.free_stator[3].frequency_hz, 38_700.0) < 1e-9);
    let mut sc = Scenario::preset("usr60").unwrap();
    sc.calibration.stator_frequency_hz = 41_000.0;
    assert!(rel(Model::build(&sc).unwrap().operating_mode_hz(), 41_000.0) < 1e-9);
    // Calibration off: E_s = 1e11 Pa as printed, frequency from the closed form.
    sc.calibration.enabled = false;
    let raw = Model::build(&sc).unwrap();
    let sec = sections(&raw);
    let k = 2.0 * PI / raw.geometry.wavelength_m;
    let want = beam_hz(sec.ds + sec.dpiezo, sec.ks, sec.ms, sec.is, k);
    assert!(rel(raw.operating_mode_hz(), want) < 1e-12);
    assert!(raw.calibration.is_none());
    // Segmented electrodes (non-uniform correction): the pair's mean is calibrated.
    let mut sc = Scenario::preset("usr60").unwrap();
    sc.model.n_waves = 9;
    sc.model.harmonics = 20;
    sc.model.electrode_shape = ElectrodeShape::Segmented;
    let seg = Model::build(&sc).unwrap();
    assert!(
        rel(seg.operating_mode_hz(), 38_700.0) < 1e-9,
        "{}",
        seg.operating_mode_hz()
    );
    // A mass override is used as is and the calibration still acts on E_s.
    let mut sc = Scenario::preset("usr60").unwrap();
    sc.overrides.stator_mass_per_area_kg_m2 = Some(40.0);
    let m = Model::build(&sc).unwrap();
    assert_eq!(m.stator.mass_per_area_kg_m2, 40.0);
    assert!(rel(m.operating_mode_hz(), 38_700.0) < 1e-9);
}

#[test]
fn stator_quality_factor_sets_modal_damping() {
    let model = usr60();
    let i = FourierBasis::sin_index(3);
    let m = &model.stator_matrices;
    let omega = 2.0 * PI * 38_700.0;
    let zeta = m.damping[(i, i)] / (2.0 * omega * m.mass[(i, i)]);
    let q = usm::scenario::MotorParameters::usr60().stator_quality_factor;
    assert!(rel(zeta, 1.0 / (2.0 * q)) < 1e-9);
}

#[test]
fn static_preload_uniform_pressure_and_springs_in_series() {
    let model = usr60();
    let sec = sections(&model);
    let st = &model.static_state;
    let (p, _) = model.scenario.motor_parameters().unwrap();
    let pressure = 250.0 / (2.0 * PI * p.contact_radius_m * p.strip_width_m);
    assert!(rel(st.pressure_pa, pressure) < 1e-12);
    // The seed: 250 N is 0.7 N/mm^2 at full contact (Section 4.2.2).
    assert!((pressure - 0.7e6).abs() < 0.005 * 0.7e6);
    // Uniform: only the constant mode is loaded.
    assert!(st
        .stator_q
        .iter()
        .skip(1)
        .chain(st.rotor_q.iter().skip(1))
        .all(|&v| v.abs() < 1e-30));
    // With k_s = 1e6 N/m^3 the displacements are ~0.7 m while the layer
    // compression is ~17 nm: their difference keeps eps * |w_s| / compression
    // ~ 1e-8 relative precision, hence the 1e-7 tolerance on the pressure field.
    for i in 0..200 {
        let x = i as f64 * sec.length / 200.0;
        let ws = model.stator_basis.value(st.stator_q.as_slice(), x);
        let wr = model.rotor_basis.value(st.rotor_q.as_slice(), x);
        let contact = sec.kn * (ws - wr);
        assert!(
            rel(contact, pressure) < 1e-7,
            "pressure at x = {x}: {contact}"
        );
        // Stator foundation and layer in series carry the preload.
        assert!(rel(ws, -pressure / sec.ks) < 1e-12);
        assert!(rel(wr, -pressure * (1.0 / sec.ks + 1.0 / sec.kn)) < 1e-12);
    }
    assert!(rel(st.layer_compression_m, pressure / sec.kn) < 1e-12);
    assert!(rel(st.spring_end_m, st.rotor_q[0] - pressure / sec.kr) < 1e-12);
}
