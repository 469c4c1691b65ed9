//! Unit tests of the layer: the zone quadrature, the zone search, the
//! closed-form normal forces and the hat pressures against quadrature.
use super::*;

fn layer(points: usize) -> LayerModel {
    LayerModel::new(
        2e-3,
        4e13,
        2.5e11,
        4e-7,
        3e-3,
        1.6e-3,
        1.7e-8,
        0.06,
        points,
        TransientFriction::Smoothed {
            mu0: 0.2,
            a: 0.0,
            alpha: 200.0,
        },
        6,
    )
}

/// The zone quadrature integrates products of two fields of degree N
/// (the integrands of forces, powers and energies) to round-off: zones
/// of every length up to the full ring, against a fine composite rule.
#[test]
fn zone_quadrature_is_exact_for_products_of_fields() {
    let m = layer(48);
    let n = m.basis.dim();
    let mut ws = m.workspace(n, n);
    let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        a[i] = ((i * 7 + 3) % 11) as f64 / 11.0 - 0.4;
        b[i] = ((i * 5 + 1) % 13) as f64 / 13.0 - 0.6;
    }
    let f = |x: f64| m.basis.value(&a, x) * m.basis.value(&b, x);
    let fine = quadrature::gauss_legendre(20);
    let length = m.length_m;
    for frac in [0.01, 0.047, 0.13, 0.33, 0.71, 1.0] {
        let full = frac == 1.0;
        let start = 0.0123;
        ws.zones.clear();
        ws.full_contact = full;
        ws.zones.push(Zone {
            start_m: start,
            end_m: start + frac * length,
            start_kind: EdgeKind::Compression,
            end_kind: EdgeKind::Compression,
        });
        let mut got = 0.0;
        m.for_each_node(&ws, |x, w| got += w * f(x));
        let want = quadrature::integrate(f, start, start + frac * length, 400, &fine);
        let scale: f64 = frac
            * length
            * a.iter().map(|v| v.abs()).sum::<f64>()
            * b.iter().map(|v| v.abs()).sum::<f64>();
        assert!(
            (got - want).abs() < 1e-14 * scale,
            "fraction {frac}: {got} vs {want}"
        );
    }
}

/// A stator wave of harmonic 3 (amplitude `amp`, travelling: its rate
/// in quadrature) plus `second * amp` on coefficient `extra`, and a
/// rotor at rest: `(q_s, v_s, q_r = v_r)`.
fn wave(n: usize, amp: f64, extra: usize, second: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut qs = vec![0.0; n];
    let mut vs = vec![0.0; n];
    qs[FourierBasis::cos_index(3)] = amp;
    qs[extra] = second * amp;
    vs[FourierBasis::sin_index(3)] = amp * 2.6e5;
    (qs, vs, vec![0.0; n])
}

fn wave_fields<'a>(qs: &'a [f64], vs: &'a [f64], qr: &'a [f64], c: f64) -> Fields<'a> {
    Fields {
        stator_q: qs,
        stator_v: vs,
        rotor_q: qr,
        rotor_v: qr,
        rotor_position_m: c,
        rotor_speed_m_s: -0.2,
    }
}

/// The topology signature's count without refinement is the zone count
/// and full contact of the refined search: from full contact (wave
/// amplitude below the precompression, 1.7e-8 m) to three zones, with a
/// first harmonic that merges and removes some of them.
#[test]
fn zone_topology_counts_the_zones_find_zones_finds() {
    let m = layer(48);
    let n = m.basis.dim();
    let mut ws = m.workspace(n, n);
    let mut kinds = std::collections::BTreeSet::new();
    for amp in [1e-9, 1.6e-8, 1.8e-8, 3e-8, 1e-7, 1e-6] {
        for second in [0.0, 0.3, 0.9] {
            for c in [0.0, 0.0123, -0.031] {
                let (qs, vs, qr) = wave(n, amp, FourierBasis::sin_index(1), second);
                let f = wave_fields(&qs, &vs, &qr, c);
                m.find_zones(&f, &mut ws);
                let want = (ws.zones.len(), ws.full_contact);
                assert_eq!(
                    m.zone_topology(&f, &mut ws),
                    want,
                    "amp {amp}, {second}, {c}"
                );
                kinds.insert(want);
            }
        }
    }
    // Every kind of topology was met: full contact and several zone counts.
    assert!(kinds.contains(&(1, true)), "{kinds:?}");
    assert!(kinds.iter().filter(|k| !k.1).count() >= 2, "{kinds:?}");
}

/// The closed-form normal stage (the zones' Gram matrix) equals the
/// zone quadrature's sums over its nodes, which integrate the same
/// products of two fields to round-off (the test above): every
/// generalized force, the resultant and the two normal powers, for
/// partial contact (narrow to wide zones, a zone wrapping the period's
/// end) and full contact, within 1e-12 of each quantity's scale.
#[test]
fn closed_form_normal_forces_equal_the_zone_quadrature() {
    let m = layer(48);
    let n = m.basis.dim();
    let mut kinds = std::collections::BTreeSet::new();
    for (amp, second, c) in [
        (1e-6, 0.2, 0.0123),
        (3e-8, 0.9, -0.031),
        (1.8e-8, 0.3, 0.0),
        (1e-9, 0.2, 0.007),
    ] {
        let (qs, vs, mut qr) = wave(n, amp, FourierBasis::sin_index(2), second);
        qr[FourierBasis::cos_index(5)] = 0.1 * amp;
        let mut vr = qr.clone();
        vr[FourierBasis::sin_index(1)] = 3e-3;
        let f = Fields {
            rotor_v: &vr,
            ..wave_fields(&qs, &vs, &qr, c)
        };
        let mut ws = m.workspace(n, n);
        ws.split_forces = true;
        m.find_zones(&f, &mut ws);
        m.normal_forces(&f, &mut ws);
        kinds.insert((ws.zones.len(), ws.full_contact));
        // The quadrature's sums, node by node.
        let (s, kn, th, cd) = (
            m.width_m,
            m.normal_stiffness_n_m3,
            m.relaxation_time_s,
            f.rotor_speed_m_s,
        );
        let (mut force, mut viscous) = (vec![0.0; n], vec![0.0; n]);
        let (mut rigid, mut normal, mut visc, mut elastic) = (0.0, 0.0, 0.0, 0.0);
        // Each quantity's scale: the integral of its integrand's modulus.
        let (mut scale, mut rigid_scale, mut viscous_scale, mut elastic_scale) =
            (0.0, 0.0, 0.0, 0.0);
        let mut row = vec![0.0; n];
        m.for_each_node(&ws, |x, w| {
            let p = m.normal_at(&ws, cd, x);
            row[0] = 1.0;
            for j in 1..=m.basis.harmonics {
                let kx = j as f64 * m.basis.wave_number() * x;
                row[2 * j - 1] = kx.cos();
                row[2 * j] = kx.sin();
            }
            for i in 0..n {
                force[i] += s * w * p.pressure * row[i];
                viscous[i] += s * w * kn * th * p.rate * row[i];
            }
            rigid -= s * w * p.pressure * p.eps_d1;
            normal += s * w * p.pressure;
            visc += s * w * kn * th * p.rate * p.rate;
            elastic += s * w * kn * p.eps * p.rate;
            scale += s * w * p.pressure.abs();
            rigid_scale += s * w * (p.pressure * p.eps_d1).abs();
            viscous_scale += s * w * kn * th * p.rate.abs();
            elastic_scale += s * w * kn * (p.eps * p.rate).abs();
        });
        let close = |got: f64, want: f64, scale: f64, what: &str| {
            assert!(
                (got - want).abs() <= 1e-12 * scale,
                "{what} (amp {amp}): {got:e} against {want:e}"
            );
        };
        for i in 0..n {
            close(ws.rotor_force[i], force[i], scale, "rotor force");
            close(ws.stator_force[i], -force[i], scale, "stator force");
            close(
                ws.stator_force_normal[i],
                -force[i],
                scale,
                "stator force, normal part",
            );
            close(
                ws.rotor_force_viscous[i],
                viscous[i],
                viscous_scale,
                "rotor viscous force",
            );
        }
        close(ws.normal_resultant_n, normal, scale, "normal resultant");
        close(ws.rigid_force_n, rigid, rigid_scale, "rigid force");
        close(
            ws.normal_viscous_power_w,
            visc,
            visc,
            "normal viscous power",
        );
        close(
            ws.normal_elastic_power_w,
            elastic,
            elastic_scale,
            "normal elastic power",
        );
    }
    // Partial contact with several zone counts, and full contact.
    assert!(kinds.contains(&(1, true)), "{kinds:?}");
    assert!(kinds.iter().filter(|k| !k.1).count() >= 2, "{kinds:?}");
}

/// The layer evaluated on `wave(n, amp, sin 2, 0.2)` with the rotor at `c`
/// and zero shear: the rotor speed and the workspace after it.
fn evaluated_on_wave(m: &LayerModel, amp: f64, c: f64) -> (f64, LayerWorkspace) {
    let n = m.basis.dim();
    let (qs, vs, qr) = wave(n, amp, FourierBasis::sin_index(2), 0.2);
    let f = wave_fields(&qs, &vs, &qr, c);
    let mut ws = m.workspace(n, n);
    let shear = vec![0.0; m.points];
    m.evaluate(&f, &shear, &mut ws);
    assert_eq!(ws.full_contact, amp < 1e-8);
    (f.rotor_speed_m_s, ws)
}

/// Hat-weighted point pressures equal a brute-force quadrature of
/// `p phi_i` over the contact set, for partial and full contact.
#[test]
fn hat_pressures_match_quadrature() {
    let m = layer(48);
    for (amp, c) in [(1e-6, 0.0123), (1e-9, -0.031)] {
        let (speed, ws) = evaluated_on_wave(&m, amp, c);
        let delta = m.spacing_m();
        let rule = quadrature::gauss_legendre(12);
        for i in 0..m.points {
            let xi = c + (i as f64 + 0.5) * delta;
            let weight = |x: f64| {
                let np = m.normal_at(&ws, speed, x);
                np.pressure * (1.0 - (x - xi).abs() / delta)
            };
            // Quadrature over the exact zones (shifted by whole periods), split at the hat's kink.
            let mut want = 0.0;
            for z in &ws.zones {
                for shift in [-2.0, -1.0, 0.0, 1.0] {
                    let (a, b) = (z.start_m + shift * m.length_m, z.end_m + shift * m.length_m);
                    for (lo, hi) in [(xi - delta, xi), (xi, xi + delta)] {
                        let (l, h) = (a.max(lo), b.min(hi));
                        if h > l {
                            want += quadrature::integrate(weight, l, h, 4, &rule);
                        }
                    }
                }
            }
            want /= delta;
            let got = ws.point_pressure_pa[i];
            // Cancellation in the second antiderivative costs ~eps (L/Delta)^2.
            let scale = 4e13 * (amp + 1.7e-8);
            assert!(
                (got - want).abs() < 1e-10 * scale,
                "point {i}: {got} vs {want}"
            );
        }
    }
}

/// Point values by zone coverage (`LayerPressure::Point` with the switched
/// Coulomb law, whose points carry stick/slip modes instead of contact
/// modes): each point's pressure is the pressure field at its own centre
/// where a zone covers it and zero elsewhere, for partial contact (zones
/// wrapping the period's end at some rotor positions) and full contact; the
/// recurrence at the lab position is the reference, so the two agree to
/// round-off of the field's scale.
#[test]
fn point_values_are_the_pressure_at_each_point() {
    let mut m = layer(48);
    m.friction = TransientFriction::CoulombSwitched {
        mu_static: 0.3,
        mu_kinetic: 0.2,
    };
    m.pressure_sampling = LayerPressure::Point;
    assert!(!m.carries_contact_modes());
    let mut covered = 0;
    for (amp, c) in [(1e-6, 0.0123), (1e-6, -0.0571), (1e-9, -0.031)] {
        let (speed, ws) = evaluated_on_wave(&m, amp, c);
        let scale = 4e13 * (amp + 1.7e-8);
        for i in 0..m.points {
            let x = m.point_position(i, c);
            let inside = ws.zones.iter().any(|z| {
                (-1..=1).any(|s| {
                    let xs = x + s as f64 * m.length_m;
                    xs >= z.start_m && xs < z.end_m
                })
            });
            let want = if inside {
                covered += 1;
                m.normal_at(&ws, speed, x).pressure.max(0.0)
            } else {
                0.0
            };
            let got = ws.point_pressure_pa[i];
            assert!(
                (got - want).abs() < 1e-12 * scale,
                "amp {amp}, c {c}, point {i}: {got} vs {want}"
            );
        }
    }
    // Both cases met: points inside and outside the zones.
    assert!(covered > m.points && covered < 3 * m.points, "{covered}");
}

/// Contact modes (point pressures with the smoothed law): the event
/// functions and the pressures they gate. A free point's function is
/// `-min(k_N eps, p)`, negative exactly where a zone covers it (its entry
/// is the fall through zero); a point in contact's is `max(k_N eps, -p)`,
/// negative only where its compression is gone under a positive pressure.
/// With every point in contact, each covered point's pressure is the field
/// at its centre, and a point outside the zones sees none; with every
/// point free, no point sees a pressure.
#[test]
fn contact_modes_gate_the_point_pressures_and_fall_at_their_switches() {
    let mut m = layer(48);
    m.pressure_sampling = LayerPressure::Point;
    assert!(m.carries_contact_modes());
    let n = m.basis.dim();
    let (qs, vs, qr) = wave(n, 1e-6, FourierBasis::sin_index(2), 0.2);
    let c = 0.0123;
    let f = wave_fields(&qs, &vs, &qr, c);
    let mut ws = m.workspace(n, n);
    let shear = vec![0.0; m.points];
    m.point_normal_values(&f, &mut ws);
    let (eps, p) = (
        ws.point_compression_pa.clone(),
        ws.point_field_pressure_pa.clone(),
    );
    let scale = 4e13 * (1e-6 + 1.7e-8);
    let mut g = vec![0.0; m.points];
    m.contact_mode_events(&vec![CONTACT_FREE; m.points], &ws, &mut g);
    let mut covered = 0;
    for i in 0..m.points {
        let x = m.point_position(i, c);
        let np = m.normal_at(&ws, f.rotor_speed_m_s, x);
        assert!((eps[i] - 4e13 * np.eps).abs() < 1e-12 * scale, "point {i}");
        assert!((p[i] - np.pressure).abs() < 1e-12 * scale, "point {i}");
        assert_eq!(g[i] < 0.0, eps[i].min(p[i]) > 0.0, "free point {i}");
        covered += usize::from(g[i] < 0.0);
    }
    assert!(covered > 0 && covered < m.points, "{covered}");
    m.contact_mode_events(&vec![CONTACT_IN; m.points], &ws, &mut g);
    for i in 0..m.points {
        assert_eq!(
            g[i] < 0.0,
            eps[i] < 0.0 && p[i] > 0.0,
            "point {i} in contact"
        );
    }
    m.evaluate_with_modes(&f, &shear, &vec![CONTACT_IN; m.points], &mut ws);
    for i in 0..m.points {
        let want = if eps[i] > 0.0 { p[i].max(0.0) } else { 0.0 };
        assert!(
            (ws.point_pressure_pa[i] - want).abs() < 1e-12 * scale,
            "point {i}"
        );
    }
    m.evaluate_with_modes(&f, &shear, &vec![CONTACT_FREE; m.points], &mut ws);
    assert!(ws.point_pressure_pa.iter().all(|&v| v == 0.0));
    assert_eq!(ws.contact_points, 0);
}
