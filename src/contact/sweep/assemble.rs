//! The outputs of a sweep: generalized forces, the rotor's rigid force, the
//! power balance's terms and the summary.

use super::ContactSolver;
use crate::contact::{ContactInputs, ContactSolution};

impl ContactSolver {
    pub(super) fn assemble(&mut self, inp: &ContactInputs, sol: &mut ContactSolution) {
        let f = sol.frame;
        let s = f.width;
        let (ds, dr) = (2 * f.ns + 1, 2 * f.nr + 1);
        let dchi = |mt: &[f64], i: usize| -> f64 {
            if i == 0 {
                0.0
            } else {
                let j = i.div_ceil(2);
                let kj = j as f64 * f.k;
                if i % 2 == 1 {
                    -kj * mt[2 * j]
                } else {
                    kj * mt[2 * j - 1]
                }
            }
        };
        sol.stator_forces.clear();
        sol.rotor_forces.clear();
        let mut power = 0.0;
        for i in 0..ds {
            let q = s * (-self.mp[i] + f.a_off * dchi(&self.mt, i));
            power += q * inp.stator_qdot_m_s[i];
            sol.stator_forces.push(q);
        }
        for i in 0..dr {
            let q = s * (self.mp[i] + f.b_off * dchi(&self.mt, i));
            power += q * inp.rotor_qdot_m_s[i];
            sol.rotor_forces.push(q);
        }
        let len = 2 * f.nb + 1;
        let mut fc = self.mt[0];
        for i in 0..len {
            fc += sol.polys.wdiff_d1[i] * self.mp[i] + f.b_off * sol.polys.wr_d2[i] * self.mt[i];
        }
        fc *= s;
        power += fc * f.c_dot;
        let acc = self.acc;
        let sm = &mut sol.summary;
        sm.normal_resultant_n = s * self.mp[0];
        sm.tangential_resultant_n = s * self.mt[0];
        sm.rotor_rigid_force_n = fc;
        sm.slip_loss_w = s * acc.slip;
        sm.viscous_loss_zone_w = s * acc.visc_zone;
        sm.viscous_loss_free_w = s * acc.visc_free;
        sm.mechanical_power_w = power;
        sm.contact_fraction = acc.contact_len / f.length;
        sm.stick_fraction = if acc.contact_len > 0.0 {
            acc.stick_len / acc.contact_len
        } else {
            0.0
        };
        sm.zone_count = sol.topo.zones.len();
        sm.relative_speed_m_s = f.rel;
        sm.quadrature_nodes = acc.nodes;
        sm.newton_iterations = acc.newton;
    }
}
