//! Eigenfrequencies: the generalized symmetric eigenproblem `K phi = omega^2 M phi`
//! solved by Cholesky of `M` (`M = L L^T`) and a symmetric eigensolver on
//! `L^-1 K L^-T`, never by inverting `M`.

use std::f64::consts::PI;

use nalgebra::{DMatrix, SymmetricEigen};
use serde::Serialize;

use super::basis::FourierBasis;
use super::matrices;
use super::Model;

/// Eigenpairs of `(K, M)`: angular frequencies squared (ascending) and
/// M-orthonormal mode shapes as columns.
pub fn generalized_eigen(
    stiffness: &DMatrix<f64>,
    mass: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>), String> {
    let chol = mass
        .clone()
        .cholesky()
        .ok_or_else(|| "mass matrix is not positive definite".to_string())?;
    let l = chol.l();
    let b = l
        .solve_lower_triangular(stiffness)
        .ok_or("singular Cholesky factor")?;
    let mut a = l
        .solve_lower_triangular(&b.transpose())
        .ok_or("singular Cholesky factor")?;
    a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let lt = l.transpose();
    let n = mass.nrows();
    let mut shapes = DMatrix::zeros(n, n);
    let mut values = Vec::with_capacity(n);
    for (col, &i) in order.iter().enumerate() {
        values.push(eig.eigenvalues[i]);
        let v = eig.eigenvectors.column(i).into_owned();
        let phi = lt
            .solve_upper_triangular(&v)
            .ok_or("singular Cholesky factor")?;
        shapes.set_column(col, &phi);
    }
    Ok((values, shapes))
}

/// Frequencies (Hz) of the (cos, sin) pair of harmonic `m` of one beam, with
/// the derivative of each eigenvalue `omega^2` along `d_stiffness`
/// (`phi^T dK phi` for M-normalised `phi`), for calibration by Newton steps.
pub fn harmonic_pair(
    stiffness: &DMatrix<f64>,
    mass: &DMatrix<f64>,
    basis: &FourierBasis,
    m: usize,
    d_stiffness: &DMatrix<f64>,
) -> Result<[(f64, f64); 2], String> {
    let (values, shapes) = generalized_eigen(stiffness, mass)?;
    let mut found = Vec::new();
    for (col, &lam) in values.iter().enumerate() {
        let phi = shapes.column(col);
        let (mut best, mut best_e) = (0, -1.0);
        let mut energy = vec![0.0; basis.harmonics + 1];
        for i in 0..basis.dim() {
            energy[FourierBasis::harmonic_of(i)] += phi[i].powi(2) * mass[(i, i)];
        }
        for (j, &e) in energy.iter().enumerate() {
            if e > best_e {
                best = j;
                best_e = e;
            }
        }
        if best == m {
            let dlam = phi.dot(&(d_stiffness * phi));
            found.push((lam, dlam));
        }
    }
    if found.len() != 2 {
        return Err(format!(
            "harmonic {m}: {} modes found, 2 expected",
            found.len()
        ));
    }
    Ok([found[0], found[1]])
}

/// One row of a mode table.
#[derive(Debug, Clone, Serialize)]
pub struct ModeRow {
    /// Wavelengths over the model length (0: constant, axial mode).
    pub m: usize,
    pub frequency_hz: f64,
    /// `frequency / free-stator operating-mode frequency`.
    pub ratio: f64,
    /// Travelling-wave excitation frequency of seed eq. (3.5),
    /// `Omega_m = (n_waves / m) omega_m` (none for m = 0).
    pub travelling_excitation_hz: Option<f64>,
    pub travelling_ratio: Option<f64>,
    /// Difference within the (cos, sin) pair, Hz (0 for a uniform motor).
    pub split_hz: f64,
    /// Share of the modal kinetic energy in the stator (coupled system).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stator_energy_fraction: Option<f64>,
}

/// The three tables `usm modes` prints.
#[derive(Debug, Clone, Serialize)]
pub struct ModeTables {
    pub n_waves: usize,
    pub operating_mode_hz: f64,
    pub free_stator: Vec<ModeRow>,
    pub free_rotor: Vec<ModeRow>,
    /// Stator and rotor pressed together (full contact, elastic normal layer only).
    pub coupled_lower: Vec<ModeRow>,
    pub coupled_upper: Vec<ModeRow>,
    /// Full contact with the layer stuck: normal and shear layer both couple
    /// (the shear couples the stator surface's tangential motion `-a w_s'`
    /// with the rotor face's `b w_r'`).
    pub stuck_lower: Vec<ModeRow>,
    pub stuck_upper: Vec<ModeRow>,
    /// Small-signal admittance of the free stator near the operating mode.
    pub free_stator_admittance: super::admittance::StatorAdmittance,
}

/// Groups eigenpairs by dominant harmonic; returns for each `m` the sorted
/// frequencies (Hz) and the stator energy fractions.
fn group_by_harmonic(
    values: &[f64],
    shapes: &DMatrix<f64>,
    mass: &DMatrix<f64>,
    bases: &[&FourierBasis],
    harmonics: usize,
) -> Vec<Vec<(f64, f64)>> {
    let mut groups = vec![Vec::new(); harmonics + 1];
    for (col, &lam) in values.iter().enumerate() {
        let phi = shapes.column(col);
        let mut energy = vec![0.0; harmonics + 1];
        let mut stator_energy = 0.0;
        let mut offset = 0;
        for (b, basis) in bases.iter().enumerate() {
            for i in 0..basis.dim() {
                let e = phi[offset + i].powi(2) * mass[(offset + i, offset + i)];
                let j = FourierBasis::harmonic_of(i);
                if j <= harmonics {
                    energy[j] += e;
                }
                if b == 0 {
                    stator_energy += e;
                }
            }
            offset += basis.dim();
        }
        let total: f64 = energy.iter().sum();
        let (m, _) = energy
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("non-empty");
        let f = lam.max(0.0).sqrt() / (2.0 * PI);
        groups[m].push((f, stator_energy / total));
    }
    for g in &mut groups {
        g.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    groups
}

fn row(m: usize, pair: &[(f64, f64)], n_waves: usize, f_op: f64, coupled: bool) -> ModeRow {
    let f = pair.iter().map(|p| p.0).sum::<f64>() / pair.len() as f64;
    let split = pair.last().unwrap().0 - pair[0].0;
    let travelling = (m > 0).then(|| n_waves as f64 / m as f64 * f);
    ModeRow {
        m,
        frequency_hz: f,
        ratio: f / f_op,
        travelling_excitation_hz: travelling,
        travelling_ratio: travelling.map(|t| t / f_op),
        split_hz: split,
        stator_energy_fraction: coupled
            .then(|| pair.iter().map(|p| p.1).sum::<f64>() / pair.len() as f64),
    }
}

fn single_table(
    groups: &[Vec<(f64, f64)>],
    n_waves: usize,
    f_op: f64,
) -> Result<Vec<ModeRow>, String> {
    groups
        .iter()
        .enumerate()
        .filter(|(_, g)| !g.is_empty())
        .map(|(m, g)| {
            let expected = if m == 0 { 1 } else { 2 };
            if g.len() != expected {
                return Err(format!(
                    "harmonic {m}: {} modes found, {expected} expected",
                    g.len()
                ));
            }
            Ok(row(m, g, n_waves, f_op, false))
        })
        .collect()
}

/// Eigenfrequencies of the free stator, the free rotor and the coupled pair.
pub fn mode_tables(model: &Model) -> Result<ModeTables, String> {
    let n_waves = model.geometry.n_waves;
    let f_op = model.operating_mode_hz();
    let sm = &model.stator_matrices;
    let rm = &model.rotor_matrices;
    let sb = &model.stator_basis;
    let rb = &model.rotor_basis;
    let (vs, ps) = generalized_eigen(&sm.stiffness, &sm.mass)?;
    let gs = group_by_harmonic(&vs, &ps, &sm.mass, &[sb], sb.harmonics);
    let (vr, pr) = generalized_eigen(&rm.stiffness, &rm.mass)?;
    let gr = group_by_harmonic(&vr, &pr, &rm.mass, &[rb], rb.harmonics);

    let s = model.geometry.strip_width_m;
    let kn = model.layer.normal_stiffness_n_m3;
    let c = matrices::layer_coupling(sb, rb, kn, s);
    let k = matrices::coupled_stiffness(
        sm,
        rm,
        &c,
        &matrices::layer_self(sb, kn, s),
        &matrices::layer_self(rb, kn, s),
    );
    let m = matrices::coupled_mass(sm, rm);
    let (vc, pc) = generalized_eigen(&k, &m)?;
    let hmax = sb.harmonics.max(rb.harmonics);
    let gc = group_by_harmonic(&vc, &pc, &m, &[sb, rb], hmax);
    let (lower, upper) = branches(&gc, n_waves, f_op);
    // Stuck layer: add k_T s integral (a chi_s' + b chi_r')^2 blocks.
    let kt = model.layer.shear_stiffness_n_m3;
    let (a, b) = (model.stator.contact_offset_m, model.rotor.contact_offset_m);
    let ns = sb.dim();
    let mut k_stuck = k.clone();
    for i in 0..ns.min(rb.dim()) {
        let g = kt * s * sb.wave_number_of(i).powi(2) * sb.gram_diagonal(i);
        k_stuck[(i, i)] += a * a * g;
        k_stuck[(ns + i, ns + i)] += b * b * g;
        k_stuck[(i, ns + i)] += a * b * g;
        k_stuck[(ns + i, i)] += a * b * g;
    }
    let (vk, pk) = generalized_eigen(&k_stuck, &m)?;
    let gk = group_by_harmonic(&vk, &pk, &m, &[sb, rb], hmax);
    let (stuck_lower, stuck_upper) = branches(&gk, n_waves, f_op);
    Ok(ModeTables {
        n_waves,
        operating_mode_hz: f_op,
        free_stator: single_table(&gs, n_waves, f_op)?,
        free_rotor: single_table(&gr, n_waves, f_op)?,
        coupled_lower: lower,
        coupled_upper: upper,
        stuck_lower,
        stuck_upper,
        free_stator_admittance: super::admittance::stator_admittance_summary(model),
    })
}

/// Splits grouped eigenfrequencies of a coupled system into two branches per harmonic.
fn branches(groups: &[Vec<(f64, f64)>], n_waves: usize, f_op: f64) -> (Vec<ModeRow>, Vec<ModeRow>) {
    let mut lower = Vec::new();
    let mut upper = Vec::new();
    for (mm, g) in groups.iter().enumerate() {
        if g.is_empty() {
            continue;
        }
        let per_branch = if mm == 0 { 1 } else { 2 };
        if g.len() == 2 * per_branch {
            lower.push(row(mm, &g[..per_branch], n_waves, f_op, true));
            upper.push(row(mm, &g[per_branch..], n_waves, f_op, true));
        } else {
            // Harmonics present in only one of the two bases.
            lower.push(row(mm, g, n_waves, f_op, true));
        }
    }
    (lower, upper)
}

impl ModeTables {
    /// Plain-text tables.
    pub fn to_text(&self) -> String {
        let mut out = format!(
            "Operating mode: m = {} wavelengths over the model, free stator (electrodes short-circuited) at {:.1} Hz\n\
             Omega_m = (n_waves / m) omega_m: travelling-wave excitation frequency at which mode m stands still in the wave frame (seed eq. 3.5)\n",
            self.n_waves, self.operating_mode_hz
        );
        let header = |title: &str| {
            format!(
                "\n{title}\n{:>4}  {:>12}  {:>9}  {:>14}  {:>9}\n",
                "m", "f [Hz]", "f/f_op", "Omega_m [Hz]", "Om/f_op"
            )
        };
        let line = |r: &ModeRow| {
            let (t, tr) = match (r.travelling_excitation_hz, r.travelling_ratio) {
                (Some(t), Some(tr)) => (format!("{t:14.1}"), format!("{tr:9.4}")),
                _ => (format!("{:>14}", "-"), format!("{:>9}", "-")),
            };
            format!(
                "{:>4}  {:>12.1}  {:>9.4}  {t}  {tr}\n",
                r.m, r.frequency_hz, r.ratio
            )
        };
        out.push_str(&header("(a) Free stator"));
        self.free_stator.iter().for_each(|r| out.push_str(&line(r)));
        out.push_str(&header("(b) Free rotor"));
        self.free_rotor.iter().for_each(|r| out.push_str(&line(r)));
        out.push_str(&format!(
            "\n(c) Stator and rotor in full contact, coupled by the elastic normal layer\n{:>4}  {:>12}  {:>9}  {:>14}  {:>9}  {:>12}  {:>9}  {:>14}  {:>9}\n",
            "m", "f1 [Hz]", "f1/f_op", "Omega1 [Hz]", "O1/f_op", "f2 [Hz]", "f2/f_op", "Omega2 [Hz]", "O2/f_op"
        ));
        out.push_str(&Self::pair_table(&self.coupled_lower, &self.coupled_upper));
        out.push_str(&format!(
            "\n(d) Full contact with the layer stuck (normal and shear layer couple)\n{:>4}  {:>12}  {:>9}  {:>14}  {:>9}  {:>12}  {:>9}  {:>14}  {:>9}\n",
            "m", "f1 [Hz]", "f1/f_op", "Omega1 [Hz]", "O1/f_op", "f2 [Hz]", "f2/f_op", "Omega2 [Hz]", "O2/f_op"
        ));
        out.push_str(&Self::pair_table(&self.stuck_lower, &self.stuck_upper));
        out.push_str(&self.free_stator_admittance.to_text());
        out
    }

    fn pair_table(lower: &[ModeRow], upper: &[ModeRow]) -> String {
        let mut out = String::new();
        for (lo, hi) in lower.iter().zip(upper.iter()) {
            let cell = |r: &ModeRow| {
                let (t, tr) = match (r.travelling_excitation_hz, r.travelling_ratio) {
                    (Some(t), Some(tr)) => (format!("{t:14.1}"), format!("{tr:9.4}")),
                    _ => (format!("{:>14}", "-"), format!("{:>9}", "-")),
                };
                format!("{:>12.1}  {:>9.4}  {t}  {tr}", r.frequency_hz, r.ratio)
            };
            out.push_str(&format!("{:>4}  {}  {}\n", lo.m, cell(lo), cell(hi)));
        }
        out
    }
}
