//! Periodic Fourier basis on the model length `L`.
//!
//! Coordinate layout (dimension `2N + 1`):
//! index 0 is the constant mode, index `2j - 1` is `cos(j k x)` and index
//! `2j` is `sin(j k x)` for `j = 1..=N`, with `k = 2 pi / L`.
//! Evaluation uses the angle-addition recurrence, so it costs two
//! trigonometric calls per point whatever `N` is, and never allocates.

use std::f64::consts::PI;

/// The periodic Fourier basis of one field (stator or rotor).
#[derive(Debug, Clone, PartialEq)]
pub struct FourierBasis {
    /// Model length `L` in metres (the period).
    pub length_m: f64,
    /// Number of harmonics `N`.
    pub harmonics: usize,
}

/// Value and first four spatial derivatives of a field at one point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FieldPoint {
    pub value: f64,
    pub d1: f64,
    pub d2: f64,
    pub d3: f64,
    pub d4: f64,
}

impl FourierBasis {
    pub fn new(length_m: f64, harmonics: usize) -> Self {
        Self {
            length_m,
            harmonics,
        }
    }

    /// Number of coordinates, `2N + 1`.
    pub fn dim(&self) -> usize {
        2 * self.harmonics + 1
    }

    /// Fundamental wave number `k = 2 pi / L` in rad/m.
    pub fn wave_number(&self) -> f64 {
        2.0 * PI / self.length_m
    }

    /// Harmonic order `j` of coordinate `index` (0 for the constant mode).
    pub fn harmonic_of(index: usize) -> usize {
        index.div_ceil(2)
    }

    /// Index of `cos(j k x)` (`j >= 1`).
    pub fn cos_index(j: usize) -> usize {
        2 * j - 1
    }

    /// Index of `sin(j k x)` (`j >= 1`).
    pub fn sin_index(j: usize) -> usize {
        2 * j
    }

    /// Calls `f(j, cos(j k x), sin(j k x), j k)` for every harmonic
    /// `j = 1..=harmonics`, walking the sines and cosines by recurrence
    /// (one `sin_cos` per call).
    #[inline]
    pub fn for_each_harmonic(&self, x: f64, mut f: impl FnMut(usize, f64, f64, f64)) {
        let k = self.wave_number();
        let (s1, c1) = (k * x).sin_cos();
        let (mut c, mut s) = (c1, s1);
        for j in 1..=self.harmonics {
            f(j, c, s, j as f64 * k);
            // (c + i s) * (c1 + i s1)
            let cn = c * c1 - s * s1;
            let sn = s * c1 + c * s1;
            c = cn;
            s = sn;
        }
    }

    /// Writes the basis functions and their derivatives of order
    /// `0..=4` at `x` into `rows[d][i]` (each row of length `dim`).
    pub fn shape_rows(&self, x: f64, rows: &mut [&mut [f64]]) {
        let orders = rows.len();
        for (d, row) in rows.iter_mut().enumerate() {
            row[0] = if d == 0 { 1.0 } else { 0.0 };
        }
        self.for_each_harmonic(x, |j, c, s, kj| {
            let ic = Self::cos_index(j);
            let is = Self::sin_index(j);
            // d/dx cos = -kj sin, d/dx sin = kj cos
            let mut dc = c;
            let mut ds = s;
            let mut scale = 1.0;
            for row in rows.iter_mut().take(orders) {
                row[ic] = scale * dc;
                row[is] = scale * ds;
                let (ndc, nds) = (-ds, dc);
                dc = ndc;
                ds = nds;
                scale *= kj;
            }
        });
    }

    /// Field value and derivatives at `x` for coefficients `q`.
    #[inline]
    pub fn eval(&self, q: &[f64], x: f64) -> FieldPoint {
        let mut p = FieldPoint {
            value: q[0],
            ..FieldPoint::default()
        };
        self.for_each_harmonic(x, |j, c, s, kj| {
            let a = q[Self::cos_index(j)];
            let b = q[Self::sin_index(j)];
            let v = a * c + b * s;
            let dv = kj * (b * c - a * s);
            let k2 = kj * kj;
            p.value += v;
            p.d1 += dv;
            p.d2 -= k2 * v;
            p.d3 -= k2 * dv;
            p.d4 += k2 * k2 * v;
        });
        p
    }

    /// Value, first and second derivative of `q` and value and first
    /// derivative of `v` at `x`, in one pass (shared trigonometric recurrence).
    /// `q` and `v` may be shorter than `dim()` (missing coefficients are zero).
    #[inline]
    pub fn eval_pair(&self, q: &[f64], v: &[f64], x: f64) -> ([f64; 3], [f64; 2]) {
        let mut a = [q.first().copied().unwrap_or(0.0), 0.0, 0.0];
        let mut b = [v.first().copied().unwrap_or(0.0), 0.0];
        let nq = q.len().saturating_sub(1) / 2;
        let nv = v.len().saturating_sub(1) / 2;
        self.for_each_harmonic(x, |j, c, s, kj| {
            if j <= nq {
                let (ca, sa) = (q[Self::cos_index(j)], q[Self::sin_index(j)]);
                let val = ca * c + sa * s;
                a[0] += val;
                a[1] += kj * (sa * c - ca * s);
                a[2] -= kj * kj * val;
            }
            if j <= nv {
                let (cb, sb) = (v[Self::cos_index(j)], v[Self::sin_index(j)]);
                b[0] += cb * c + sb * s;
                b[1] += kj * (sb * c - cb * s);
            }
        });
        (a, b)
    }

    /// The values of two fields of this basis's dimension at `x`, in one
    /// pass of the recurrence.
    #[inline]
    pub fn eval_two(&self, a: &[f64], b: &[f64], x: f64) -> (f64, f64) {
        let (mut va, mut vb) = (a[0], b[0]);
        let (a, b) = (&a[1..=2 * self.harmonics], &b[1..=2 * self.harmonics]);
        self.for_each_harmonic(x, |j, c, s, _| {
            let m = 2 * (j - 1);
            va += a[m] * c + a[m + 1] * s;
            vb += b[m] * c + b[m + 1] * s;
        });
        (va, vb)
    }

    /// An antiderivative of the field: `q0 x + sum (a_j sin(jkx) - b_j cos(jkx)) / (jk)`.
    /// Not periodic when `q0 != 0`; differences give exact integrals over any interval.
    #[inline]
    pub fn antiderivative(&self, q: &[f64], x: f64) -> f64 {
        let mut v = q[0] * x;
        self.for_each_harmonic(x, |j, c, s, kj| {
            v += (q[Self::cos_index(j)] * s - q[Self::sin_index(j)] * c) / kj;
        });
        v
    }

    /// Field value only.
    #[inline]
    pub fn value(&self, q: &[f64], x: f64) -> f64 {
        let mut v = q[0];
        self.for_each_harmonic(x, |j, c, s, _| {
            v += q[Self::cos_index(j)] * c + q[Self::sin_index(j)] * s;
        });
        v
    }

    /// Integral over one period of `chi_i * chi_j` (the Gram matrix is
    /// diagonal: `L` for the constant mode, `L/2` otherwise).
    pub fn gram_diagonal(&self, index: usize) -> f64 {
        if index == 0 {
            self.length_m
        } else {
            0.5 * self.length_m
        }
    }

    /// Wave number of coordinate `index` (`j k`).
    pub fn wave_number_of(&self, index: usize) -> f64 {
        Self::harmonic_of(index) as f64 * self.wave_number()
    }

    /// Coefficients of a pure travelling wave `A cos(m k x - phase)`:
    /// `A cos(phase) cos(mkx) + A sin(phase) sin(mkx)`.
    pub fn travelling_wave(&self, q: &mut [f64], m: usize, amplitude_m: f64, phase_rad: f64) {
        q.iter_mut().for_each(|v| *v = 0.0);
        q[Self::cos_index(m)] = amplitude_m * phase_rad.cos();
        q[Self::sin_index(m)] = amplitude_m * phase_rad.sin();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_matches_direct_sum() {
        let b = FourierBasis::new(0.06, 7);
        let q: Vec<f64> = (0..b.dim())
            .map(|i| ((i * 37 % 11) as f64 - 5.0) * 1e-7)
            .collect();
        let k = b.wave_number();
        for &x in &[0.0, 0.0123, 0.031, 0.0599] {
            let mut v = q[0];
            let mut d2 = 0.0;
            for j in 1..=7 {
                let (s, c) = ((j as f64) * k * x).sin_cos();
                let a = q[2 * j - 1];
                let bb = q[2 * j];
                v += a * c + bb * s;
                d2 -= (j as f64 * k).powi(2) * (a * c + bb * s);
            }
            let p = b.eval(&q, x);
            assert!((p.value - v).abs() < 1e-18);
            assert!((p.d2 - d2).abs() < 1e-12 * d2.abs().max(1.0));
            assert!((b.value(&q, x) - v).abs() < 1e-18);
        }
    }

    #[test]
    fn antiderivative_integrates_exactly() {
        // Differences of the antiderivative equal the Gauss-Legendre integral
        // of the field (exact to rounding for this trig polynomial).
        let b = FourierBasis::new(0.06, 5);
        let q: Vec<f64> = (0..b.dim()).map(|i| 0.3 - 0.07 * i as f64).collect();
        let rule = crate::model::quadrature::gauss_legendre(20);
        for &(x0, x1) in &[(0.0, 0.011), (0.011, 0.07), (-0.02, 0.13)] {
            let exact = b.antiderivative(&q, x1) - b.antiderivative(&q, x0);
            let quad = crate::model::quadrature::integrate(|x| b.value(&q, x), x0, x1, 8, &rule);
            assert!((exact - quad).abs() < 1e-14, "{exact} vs {quad}");
        }
    }

    #[test]
    fn shape_rows_are_derivatives() {
        let b = FourierBasis::new(1.0, 4);
        let n = b.dim();
        let mut r0 = vec![0.0; n];
        let mut r2 = vec![0.0; n];
        let mut r1 = vec![0.0; n];
        {
            let mut rows: [&mut [f64]; 3] = [&mut r0, &mut r1, &mut r2];
            b.shape_rows(0.3, &mut rows);
        }
        let q: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.3).collect();
        let p = b.eval(&q, 0.3);
        let dot = |r: &[f64]| r.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>();
        assert!((dot(&r0) - p.value).abs() < 1e-12);
        assert!((dot(&r1) - p.d1).abs() < 1e-10);
        assert!((dot(&r2) - p.d2).abs() < 1e-9);
    }
}
