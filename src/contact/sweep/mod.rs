//! The steady-wave sweep: zones, stick/slip subzones, integrals.
//!
//! One evaluation: `prepare` builds the frame and the field polynomials,
//! `start` picks where the periodic sweep begins, `partial` or `full` sweeps
//! the period zone by zone (`zone`, `smoothed`) with the roots found by
//! `search` and the integrals by `quadrature`, and `assemble` turns the
//! integrals into forces. `point` evaluates a stored solution.

mod assemble;
mod full;
mod partial;
mod point;
mod prepare;
mod quadrature;
mod search;
mod smoothed;
mod start;
#[cfg(test)]
mod timing;
mod zone;

use super::roots::{SampleLog, SearchSettings};
use super::trig::{gauss_legendre_unit, gauss_phase_limit, Collocation, IntervalTables};
use super::{
    ContactError, ContactInputs, ContactOptions, ContactParameters, ContactSolution, Frame, Polys,
    MAX_HARMONICS,
};
use start::Start;
use std::cell::Cell;

pub(crate) use point::stresses_at;

/// Read-only view of one evaluation's frame and polynomials.
#[derive(Clone, Copy)]
pub(crate) struct Ctx<'a> {
    pub f: &'a Frame,
    pub p: &'a Polys,
}

#[inline]
fn sgn(v: f64) -> f64 {
    if v >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

impl<'a> Ctx<'a> {
    #[inline]
    pub fn x(&self, x0: f64, xi: f64) -> f64 {
        x0 + self.f.dir * xi
    }

    #[inline]
    fn decay(&self, dist: f64) -> f64 {
        if self.f.theta > 0.0 {
            (-dist / self.f.ell).exp()
        } else {
            0.0
        }
    }
}

/// Accumulated integrals of one sweep (per unit strip width).
#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    slip: f64,
    visc_zone: f64,
    visc_free: f64,
    stick_len: f64,
    contact_len: f64,
    nodes: usize,
    newton: usize,
}

/// Scratch of the Gauss collocation.
#[derive(Debug, Clone, Default)]
struct CollocWork {
    p: Vec<f64>,
    rn: Vec<f64>,
    v0: Vec<f64>,
    x: Vec<f64>,
    u: Vec<f64>,
    g: Vec<f64>,
    f: Vec<f64>,
    jac: Vec<f64>,
    res: Vec<f64>,
    mat: Vec<f64>,
}

/// Contact solver: parameters, numerical options and the reusable
/// workspace. One solver serves any number of [`ContactSolution`]s.
#[derive(Debug, Clone)]
pub struct ContactSolver {
    params: ContactParameters,
    options: ContactOptions,
    capacity: usize,
    gauss: Vec<(Vec<f64>, Vec<f64>)>,
    gauss_limit: Vec<f64>,
    colloc: Collocation,
    colloc_limit: f64,
    log: SampleLog,
    mp: Vec<f64>,
    mt: Vec<f64>,
    tmp: Vec<f64>,
    tables: IntervalTables,
    /// `1 / (m k)` for the current period (recomputed when `L` changes).
    inv_kj: Vec<f64>,
    inv_kj_length: f64,
    pad: [Vec<f64>; 5],
    acc: Acc,
    settings: SearchSettings,
    cw: CollocWork,
    probes: Cell<usize>,
}

impl ContactSolver {
    /// Solver for fields of up to `max_harmonics` harmonics.
    pub fn new(
        params: ContactParameters,
        options: ContactOptions,
        max_harmonics: usize,
    ) -> Result<Self, ContactError> {
        params.validate()?;
        if max_harmonics > MAX_HARMONICS {
            return Err(ContactError::TooManyHarmonics {
                harmonics: max_harmonics,
                capacity: MAX_HARMONICS,
            });
        }
        let nmax_nodes = options.max_gauss_nodes.clamp(4, 64);
        let mut gauss = vec![(Vec::new(), Vec::new())];
        let mut gauss_limit = vec![0.0];
        for n in 1..=nmax_nodes {
            gauss.push(gauss_legendre_unit(n));
            gauss_limit.push(gauss_phase_limit(n, options.quadrature_tolerance));
        }
        let s = options.collocation_stages.clamp(2, 16);
        let colloc = Collocation::new(s);
        let colloc_limit =
            gauss_phase_limit(s, options.collocation_quadrature_tolerance.max(1e-16));
        let len = 2 * max_harmonics + 1;
        let v = |n: usize| vec![0.0; n];
        Ok(Self {
            params,
            options,
            capacity: max_harmonics,
            gauss,
            gauss_limit,
            colloc,
            colloc_limit,
            log: SampleLog::with_capacity(1024),
            mp: v(len),
            mt: v(len),
            tmp: v(len),
            tables: IntervalTables::with_capacity(2 * max_harmonics + 2),
            inv_kj: v(2 * max_harmonics + 2),
            inv_kj_length: 0.0,
            pad: [v(len), v(len), v(len), v(len), v(len)],
            acc: Acc::default(),
            settings: SearchSettings {
                min_step: 0.0,
                max_step: 0.0,
                tangency_length: 0.0,
                root_tol: 0.0,
            },
            cw: CollocWork {
                p: v(s),
                rn: v(s),
                v0: v(s),
                x: v(s),
                u: v(s),
                g: v(s),
                f: v(s),
                jac: v(s),
                res: v(s),
                mat: v(s * s),
            },
            probes: Cell::new(0),
        })
    }

    pub fn parameters(&self) -> &ContactParameters {
        &self.params
    }

    pub fn options(&self) -> &ContactOptions {
        &self.options
    }

    /// Largest number of harmonics this solver accepts.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// A solution with buffers sized for this solver.
    pub fn new_solution(&self) -> ContactSolution {
        ContactSolution::new(self.capacity)
    }

    /// Solves the contact for `inputs`, warm-started from `solution` when it
    /// holds a previous result, and writes the result into `solution`.
    pub fn solve(
        &mut self,
        inputs: &ContactInputs,
        solution: &mut ContactSolution,
    ) -> Result<(), ContactError> {
        let warm = solution.valid;
        let r = self.solve_impl(inputs, solution, warm);
        if r.is_err() {
            solution.valid = false;
        }
        r
    }

    /// Like [`ContactSolver::solve`] but ignores any previous result.
    pub fn solve_cold(
        &mut self,
        inputs: &ContactInputs,
        solution: &mut ContactSolution,
    ) -> Result<(), ContactError> {
        let r = self.solve_impl(inputs, solution, false);
        if r.is_err() {
            solution.valid = false;
        }
        r
    }

    fn solve_impl(
        &mut self,
        inp: &ContactInputs,
        sol: &mut ContactSolution,
        warm: bool,
    ) -> Result<(), ContactError> {
        self.prepare(inp, sol)?;
        self.probes.set(0);
        let start = self.choose_start(sol, warm);
        sol.valid = false;
        match start {
            Start::Free { x, ec, u } => self.solve_partial(sol, x, ec, u)?,
            Start::Full { x, u, hint } => self.solve_full(sol, x, u, hint)?,
        }
        self.assemble(inp, sol);
        sol.summary.warm_started = warm;
        sol.summary.probes = self.probes.get();
        sol.colloc_c.clone_from(&self.colloc.c);
        sol.colloc_bary.clone_from(&self.colloc.bary);
        sol.valid = true;
        Ok(())
    }

    fn reset_acc(&mut self, nb: usize) {
        self.acc = Acc::default();
        let len = 2 * nb + 1;
        self.mp[..len].iter_mut().for_each(|v| *v = 0.0);
        self.mt[..len].iter_mut().for_each(|v| *v = 0.0);
    }
}
