//! Topology changes along one-parameter families of fields: a zone is born,
//! two zones merge, a stick subzone vanishes. The signature changes exactly
//! there, and the corresponding indicator (extrapolated from either side)
//! reaches zero at the same parameter value.
use crate::contact_common;
use contact_common::*;
use usm::contact::{
    indicator_labels, indicators, ContactSolution, IndicatorKind, IndicatorLabel, TopologySignature,
};
use usm::friction::FrictionLaw;

const AMP: f64 = 1.5e-6;
const W0: f64 = 1.0e-6;
const BUMP: f64 = 1.0e-6;

struct Family {
    law: FrictionLaw,
    theta: f64,
    /// Bump centre offset from the trough at lambda/2 (m).
    shift: f64,
    /// Rotor speed as a function of the parameter, or fixed.
    speed: fn(f64) -> f64,
    /// Bump scale as a function of the parameter.
    bump: fn(f64) -> f64,
    /// Raised cosine `B (1 + cos k(x - x_b))/2` instead of the Fejer bump.
    raised: bool,
    w0: f64,
}

impl Family {
    fn solve(&self, lam: f64) -> ContactSolution {
        let b = basis(HARMONICS);
        let vw = wave_speed();
        let k = b.wave_number();
        let mut qs = vec![0.0; b.dim()];
        b.travelling_wave(&mut qs, WAVES, AMP, 0.0);
        // Fejer-like bump of height 3 B at x_b (lowers the other troughs).
        let xb = 0.5 * LAMBDA + self.shift;
        let bb = (self.bump)(lam) * BUMP;
        if self.raised {
            let (s, c) = (k * xb).sin_cos();
            qs[0] += 0.5 * bb;
            qs[1] += 0.5 * bb * c;
            qs[2] += 0.5 * bb * s;
        }
        for j in (1..=6).filter(|_| !self.raised) {
            let w = bb * (1.0 - j as f64 / 7.0);
            let (s, c) = (j as f64 * k * xb).sin_cos();
            qs[2 * j - 1] += w * c;
            qs[2 * j] += w * s;
        }
        let qsd = usm::contact::travelling_rate(&b, &qs, vw);
        let (qr, qrd) = rigid_rotor(&b, self.w0);
        let mut s = solver(self.law, self.theta, HARMONICS);
        let mut sol = s.new_solution();
        s.solve(
            &inputs(&b, &b, &qs, &qsd, &qr, &qrd, (self.speed)(lam), vw, 0.0),
            &mut sol,
        )
        .unwrap();
        // Every indicator is positive while the solver's topology holds (up to
        // rounding relative to the indicators of its kind, at an event).
        let mut ind = [0.0; 512];
        let mut lab = [IndicatorLabel {
            kind: IndicatorKind::ZoneLength,
            zone: 0,
            subzone: 0,
        }; 512];
        let n = indicators(&sol, &mut ind);
        indicator_labels(&sol, &mut lab);
        for i in 0..n {
            let scale = (0..n)
                .filter(|&j| lab[j].kind == lab[i].kind)
                .map(|j| ind[j].abs())
                .fold(0.0, f64::max);
            assert!(
                ind[i] >= -1e-12 * scale,
                "lam {lam}: indicator {:?} = {}",
                lab[i],
                ind[i]
            );
        }
        sol
    }

    fn signature(&self, lam: f64) -> TopologySignature {
        self.solve(lam).signature()
    }

    /// First parameter in (a, b) where `key(signature)` differs from its value
    /// at `a` (bisected to rounding); also returns the signatures either side.
    fn locate(
        &self,
        a: f64,
        b: f64,
        key: fn(&TopologySignature) -> usize,
    ) -> (f64, TopologySignature, TopologySignature) {
        let s0 = self.signature(a);
        let k0 = key(&s0);
        let n = 400;
        let mut lo = a;
        let mut hi = b;
        for i in 1..=n {
            let l = a + (b - a) * i as f64 / n as f64;
            if key(&self.signature(l)) != k0 {
                hi = l;
                break;
            }
            lo = l;
        }
        assert!(
            key(&self.signature(hi)) != k0,
            "no topology change in range"
        );
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if mid == lo || mid == hi {
                break;
            }
            if key(&self.signature(mid)) == k0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        // The signature itself changes at the same place.
        assert!(self.signature(lo) != self.signature(hi));
        (0.5 * (lo + hi), self.signature(lo), self.signature(hi))
    }
}

fn zone_count(s: &TopologySignature) -> usize {
    s.zone_count as usize
}

fn subzone_count(s: &TopologySignature) -> usize {
    s.patterns().iter().map(|p| p.count as usize).sum()
}

/// Smallest indicator of `kind` (and its label).
fn smallest(
    sol: &ContactSolution,
    kind: IndicatorKind,
    filter: impl Fn(&ContactSolution, &IndicatorLabel) -> bool,
) -> f64 {
    let mut v = [0.0; 512];
    let mut l = [IndicatorLabel {
        kind,
        zone: 0,
        subzone: 0,
    }; 512];
    let n = indicators(sol, &mut v);
    assert_eq!(indicator_labels(sol, &mut l), n);
    (0..n)
        .filter(|&i| l[i].kind == kind && filter(sol, &l[i]))
        .map(|i| v[i])
        .fold(f64::INFINITY, f64::min)
}

/// Zero of the quadratic through (lam_i, g_i), i = 0..3, nearest to `near`.
fn extrapolate(lams: [f64; 3], g: [f64; 3], near: f64) -> f64 {
    let [x0, x1, x2] = lams;
    let [g0, g1, g2] = g;
    let d01 = (g1 - g0) / (x1 - x0);
    let d12 = (g2 - g1) / (x2 - x1);
    let c2 = (d12 - d01) / (x2 - x0);
    // g = g0 + d01 (x - x0) + c2 (x - x0)(x - x1): Newton from `near`.
    let mut x = near;
    for _ in 0..50 {
        let f = g0 + d01 * (x - x0) + c2 * (x - x0) * (x - x1);
        let df = d01 + c2 * (2.0 * x - x0 - x1);
        x -= f / df;
    }
    x
}

fn any(_: &ContactSolution, _: &IndicatorLabel) -> bool {
    true
}

#[test]
fn zone_birth_matches_closed_form_and_indicator() {
    for theta in [0.0, 4e-7] {
        let fam = Family {
            law: FrictionLaw::coulomb(0.2),
            theta,
            shift: 0.0,
            speed: |_| -0.1,
            bump: |l| l,
            raised: false,
            w0: W0,
        };
        let (lam, s0, s1) = fam.locate(0.5, 1.2, zone_count);
        assert_eq!(
            s0.zone_count as usize + 1,
            s1.zone_count as usize,
            "one zone is born"
        );
        // Closed form (theta = 0): the bump top -A + 3 lam B - w0 reaches zero.
        let exact = (AMP + W0) / (3.0 * BUMP);
        assert!(
            (lam - exact).abs() < 1e-8,
            "theta {theta}: located {lam} vs {exact}"
        );
        eprintln!(
            "theta {theta}: theta: |lam - exact| = {:.1e}",
            (lam - exact).abs()
        );
        // Old side: the clearance of the free region shrinks linearly to zero.
        let d = 1e-4;
        let lams = [lam - d, lam - 2.0 * d, lam - 3.0 * d];
        let g = lams.map(|l| smallest(&fam.solve(l), IndicatorKind::GapClearance, any));
        assert!(g[0] < g[1] && g[1] < g[2]);
        let from_old = extrapolate(lams, g, lam);
        assert!(
            (from_old - lam).abs() < 1e-8,
            "clearance zero {from_old} vs signature {lam}"
        );
        eprintln!(
            "theta {theta}: clearance zero: |from_old - lam| = {:.1e}",
            (from_old - lam).abs()
        );
        if theta == 0.0 {
            // -max eps = A - 3 lam B + w0 exactly.
            assert!((g[0] - (AMP + W0 - 3.0 * lams[0] * BUMP)).abs() < 1e-12 * AMP);
        }
        // New side: the newborn zone's length grows like sqrt(lam - lam*).
        let d = 1e-7;
        let lams = [lam + d, lam + 2.0 * d, lam + 3.0 * d];
        let g = lams.map(|l| smallest(&fam.solve(l), IndicatorKind::ZoneLength, any).powi(2));
        if theta == 0.0 {
            let from_new = extrapolate(lams, g, lam);
            assert!(
                (from_new - lam).abs() < 1e-8,
                "zone length zero {from_new} vs signature {lam}"
            );
            eprintln!(
                "theta {theta}: zone length zero: |from_new - lam| = {:.1e}",
                (from_new - lam).abs()
            );
        } else {
            // Viscous layer: the exit side grows like (lam - lam*) and the entry
            // side like its square root, so only check that the length vanishes.
            let near = smallest(&fam.solve(lam + 1e-12), IndicatorKind::ZoneLength, any);
            assert!(
                near < 1e-2 * g[0].sqrt(),
                "zone length {near} at lam* + 1e-12"
            );
        }
    }
}

#[test]
fn zone_merge_matches_gap_indicator() {
    for theta in [0.0, 4e-7] {
        // A raised cosine lifts the trough at lambda/2 until its two crest zones merge.
        let fam = Family {
            law: FrictionLaw::coulomb(0.2),
            theta,
            shift: 0.0,
            speed: |_| -0.1,
            bump: |l| l,
            raised: true,
            w0: W0,
        };
        let (lam, s0, s1) = fam.locate(1.5, 3.0, zone_count);
        if theta == 0.0 {
            // Closed form: the trough -A - w0 + lam B reaches zero.
            let exact = (AMP + W0) / BUMP;
            assert!((lam - exact).abs() < 1e-8, "merge at {lam} vs {exact}");
            eprintln!(
                "theta {theta}: merge at: |lam - exact| = {:.1e}",
                (lam - exact).abs()
            );
            eprintln!(
                "merge theta {theta}: closed form diff {:.1e}",
                (lam - exact).abs()
            );
        }
        assert_eq!(
            s0.zone_count as usize,
            s1.zone_count as usize + 1,
            "two zones merge into one"
        );
        let d = 1e-7;
        let lams = [lam - d, lam - 2.0 * d, lam - 3.0 * d];
        let g = lams.map(|l| smallest(&fam.solve(l), IndicatorKind::GapLength, any).powi(2));
        if theta == 0.0 {
            // The gap closes like sqrt(lam* - lam) about the local minimum of eps.
            let from_old = extrapolate(lams, g, lam);
            assert!(
                (from_old - lam).abs() < 1e-8,
                "gap zero {from_old} vs signature {lam}"
            );
            eprintln!(
                "theta {theta}: gap zero: |from_old - lam| = {:.1e}",
                (from_old - lam).abs()
            );
        } else {
            // Viscous: the exit side moves linearly, the entry side like a square
            // root; check that the gap closes at the located value.
            let near = smallest(&fam.solve(lam - 1e-12), IndicatorKind::GapLength, any);
            assert!(
                near < 1e-2 * g[0].sqrt(),
                "gap length {near} at lam* - 1e-12"
            );
        }
        // New side: the merged zone's interior minimum of p rises from zero.
        let d = 1e-4;
        let lams = [lam + d, lam + 2.0 * d, lam + 3.0 * d];
        let g = lams.map(|l| smallest(&fam.solve(l), IndicatorKind::ZoneMinPressure, any));
        let from_new = extrapolate(lams, g, lam);
        assert!(
            (from_new - lam).abs() < 1e-8,
            "min pressure zero {from_new} vs signature {lam}"
        );
        eprintln!(
            "theta {theta}: min pressure zero: |from_new - lam| = {:.1e}",
            (from_new - lam).abs()
        );
    }
}

#[test]
fn stick_subzone_vanishes_with_speed() {
    for theta in [0.0, 4e-7] {
        // Pure wave, deep contact; the speed is the parameter.
        let fam = Family {
            law: FrictionLaw::coulomb(0.2),
            theta,
            shift: 0.0,
            speed: |l| -l,
            // A small bump makes the zones differ, so one stick vanishes first.
            bump: |_| 0.05,
            raised: false,
            w0: 0.0,
        };
        let (lam, s0, s1) = fam.locate(0.40, 0.48, subzone_count);
        assert_eq!(s0.zone_count, s1.zone_count);
        assert_eq!(
            subzone_count(&s0),
            subzone_count(&s1) + 2,
            "a stick subzone vanishes (its slip neighbours join)"
        );
        let changed: Vec<usize> = (0..s0.zone_count as usize)
            .filter(|&i| s0.zones[i] != s1.zones[i])
            .collect();
        assert_eq!(changed.len(), 1);
        assert!(s0.zones[changed[0]]
            .kinds()
            .contains(&usm::contact::SubzoneKind::Stick));
        // Lengths vanish like sqrt(lam* - lam): small steps for the squared fit.
        let d = 1e-7;
        let is_stick = |sol: &ContactSolution, l: &IndicatorLabel| {
            sol.subzones_of(&sol.zones()[l.zone])[l.subzone].kind
                == usm::contact::SubzoneKind::Stick
        };
        let lams = [lam - d, lam - 2.0 * d, lam - 3.0 * d];
        let g =
            lams.map(|l| smallest(&fam.solve(l), IndicatorKind::SubzoneLength, is_stick).powi(2));
        let from_old = extrapolate(lams, g, lam);
        assert!(
            (from_old - lam).abs() < 1e-8,
            "stick length zero {from_old} vs signature {lam}"
        );
        eprintln!(
            "theta {theta}: stick length zero: |from_old - lam| = {:.1e}",
            (from_old - lam).abs()
        );
        let d = 1e-4;
        let lams = [lam + d, lam + 2.0 * d, lam + 3.0 * d];
        let g = lams.map(|l| smallest(&fam.solve(l), IndicatorKind::SlipSpeed, any));
        let from_new = extrapolate(lams, g, lam);
        assert!(
            (from_new - lam).abs() < 1e-8,
            "slip speed zero {from_new} vs signature {lam}"
        );
        eprintln!(
            "theta {theta}: slip speed zero: |from_new - lam| = {:.1e}",
            (from_new - lam).abs()
        );
    }
}
