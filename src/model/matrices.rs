//! Galerkin matrices of the beams and of the normal contact layer.
//!
//! Energies per strip of width `s` (Rayleigh beam on a viscoelastic foundation):
//! `T = 1/2 s integral(m w_dot^2 + I w_dot'^2)`, `U = 1/2 s integral(D w''^2 + k_f w^2)`,
//! dissipation `1/2 s integral(d_f w_dot^2)`. For a uniform beam on the Fourier
//! basis the matrices are diagonal; they are kept as general matrices so that
//! imperfections (non-uniform electrodes, a split of the operating pair) fit.

use nalgebra::{DMatrix, DVector};

use super::basis::FourierBasis;
use super::{BeamSection, LayerProperties, StaticEquilibrium};

/// Mass, damping and stiffness matrices of one beam.
#[derive(Debug, Clone)]
pub struct StructuralMatrices {
    pub mass: DMatrix<f64>,
    pub damping: DMatrix<f64>,
    pub stiffness: DMatrix<f64>,
}

/// Matrices of a uniform beam on `basis`.
pub fn beam_matrices(
    basis: &FourierBasis,
    section: &BeamSection,
    width_m: f64,
) -> StructuralMatrices {
    let n = basis.dim();
    let mut mass = DMatrix::zeros(n, n);
    let mut damping = DMatrix::zeros(n, n);
    let mut stiffness = DMatrix::zeros(n, n);
    for i in 0..n {
        let k = basis.wave_number_of(i);
        let g = width_m * basis.gram_diagonal(i);
        mass[(i, i)] = g * (section.mass_per_area_kg_m2 + section.rotary_inertia_kg * k * k);
        damping[(i, i)] = g * section.foundation_damping_ns_m3;
        stiffness[(i, i)] =
            g * (section.bending_stiffness_n_m * k.powi(4) + section.foundation_stiffness_n_m3);
    }
    StructuralMatrices {
        mass,
        damping,
        stiffness,
    }
}

/// `s integral(chi_i'' chi_j'')`: the stiffness per unit bending stiffness.
pub fn bending_unit(basis: &FourierBasis, width_m: f64) -> DMatrix<f64> {
    let n = basis.dim();
    let mut k = DMatrix::zeros(n, n);
    for i in 0..n {
        k[(i, i)] = width_m * basis.wave_number_of(i).powi(4) * basis.gram_diagonal(i);
    }
    k
}

/// `k_N s integral(chi_i^s chi_j^r)`: the normal layer's coupling block between
/// a stator basis and a rotor basis on the same length (full contact).
pub fn layer_coupling(
    stator: &FourierBasis,
    rotor: &FourierBasis,
    normal_stiffness_n_m3: f64,
    width_m: f64,
) -> DMatrix<f64> {
    let mut c = DMatrix::zeros(stator.dim(), rotor.dim());
    for i in 0..stator.dim().min(rotor.dim()) {
        c[(i, i)] = normal_stiffness_n_m3 * width_m * stator.gram_diagonal(i);
    }
    c
}

/// Stiffness of stator and rotor pressed together in full contact, coupled
/// only by the elastic normal layer: `[[K_s + C_ss, -C], [-C^T, K_r + C_rr]]`.
pub fn coupled_stiffness(
    stator: &StructuralMatrices,
    rotor: &StructuralMatrices,
    coupling: &DMatrix<f64>,
    stator_self: &DMatrix<f64>,
    rotor_self: &DMatrix<f64>,
) -> DMatrix<f64> {
    let ns = stator.stiffness.nrows();
    let nr = rotor.stiffness.nrows();
    let mut k = DMatrix::zeros(ns + nr, ns + nr);
    k.view_mut((0, 0), (ns, ns))
        .copy_from(&(&stator.stiffness + stator_self));
    k.view_mut((ns, ns), (nr, nr))
        .copy_from(&(&rotor.stiffness + rotor_self));
    k.view_mut((0, ns), (ns, nr)).copy_from(&(-coupling));
    k.view_mut((ns, 0), (nr, ns))
        .copy_from(&(-coupling.transpose()));
    k
}

/// Block-diagonal mass of the coupled system.
pub fn coupled_mass(stator: &StructuralMatrices, rotor: &StructuralMatrices) -> DMatrix<f64> {
    let ns = stator.mass.nrows();
    let nr = rotor.mass.nrows();
    let mut m = DMatrix::zeros(ns + nr, ns + nr);
    m.view_mut((0, 0), (ns, ns)).copy_from(&stator.mass);
    m.view_mut((ns, ns), (nr, nr)).copy_from(&rotor.mass);
    m
}

/// Self-coupling blocks `k_N s integral(chi_i chi_j)` on one basis.
pub fn layer_self(basis: &FourierBasis, normal_stiffness_n_m3: f64, width_m: f64) -> DMatrix<f64> {
    layer_coupling(basis, basis, normal_stiffness_n_m3, width_m)
}

/// Static equilibrium in full contact under the preload.
///
/// The preload is defined as the force the contact carries at rest: the disc
/// spring (the rotor foundation `k_r`) is pre-compressed so that, at
/// equilibrium, it pushes the rotor with exactly that force. Displacements are
/// measured from the unloaded, just-touching configuration.
pub fn static_equilibrium(
    stator_basis: &FourierBasis,
    rotor_basis: &FourierBasis,
    stator: &StructuralMatrices,
    rotor: &StructuralMatrices,
    layer: &LayerProperties,
    width_m: f64,
    model_preload_n: f64,
) -> Option<StaticEquilibrium> {
    // Unknowns (q_s, d = q_s - q_r) on the common harmonics: in (q_s, q_r)
    // the stiff layer (k_N ~ 4e13) over the soft foundation (k_s ~ 1e6 N/m^3)
    // makes the system ill-conditioned (~1e7); in (q_s, d) it is triangular
    // for the constant mode. Stator: K_s q_s + C d = 0. Rotor, with the disc
    // spring's force at equilibrium equal to the preload (so k_r of the
    // constant mode is excluded): K_r' (q_s - d) - C d = f_r.
    let n = stator_basis.dim().min(rotor_basis.dim());
    let c = layer_coupling(
        stator_basis,
        rotor_basis,
        layer.normal_stiffness_n_m3,
        width_m,
    )
    .view((0, 0), (n, n))
    .into_owned();
    let ks = stator.stiffness.view((0, 0), (n, n)).into_owned();
    let mut kr = rotor.stiffness.view((0, 0), (n, n)).into_owned();
    let rotor_stiffness_k_r = rotor.stiffness[(0, 0)]; // constant mode: k_r s L
    kr[(0, 0)] -= rotor_stiffness_k_r;
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, 0), (n, n)).copy_from(&ks);
    a.view_mut((0, n), (n, n)).copy_from(&c);
    a.view_mut((n, 0), (n, n)).copy_from(&kr);
    a.view_mut((n, n), (n, n)).copy_from(&(-(&kr + &c)));
    let mut f = DVector::zeros(2 * n);
    f[n] = -model_preload_n;
    // Singular or overflowing only for parameters far outside any motor
    // (found by the fuzzer: a stiffness of 1e300 next to one of 1e-168).
    let sol = a
        .lu()
        .solve(&f)
        .filter(|x| x.iter().all(|v| v.is_finite()))?;
    let mut stator_q = DVector::zeros(stator_basis.dim());
    let mut rotor_q = DVector::zeros(rotor_basis.dim());
    for i in 0..n {
        stator_q[i] = sol[i];
        rotor_q[i] = sol[i] - sol[n + i];
    }
    let area = width_m * stator_basis.length_m;
    let pressure_pa = model_preload_n / area;
    // Spring end: k_r (w_r - w_end) s L = preload pushing down  =>  w_end = w_r - p / k_r.
    let k_r = rotor_stiffness_k_r / area;
    let spring_end_m = if k_r > 0.0 {
        rotor_q[0] - pressure_pa / k_r
    } else {
        f64::NEG_INFINITY
    };
    Some(StaticEquilibrium {
        stator_q,
        rotor_q,
        pressure_pa,
        layer_compression_m: pressure_pa / layer.normal_stiffness_n_m3,
        spring_end_m,
    })
}
