//! Component costs of the sweep.

use super::*;
use crate::contact::SearchFn;
use crate::model::basis::FourierBasis;

/// Component costs (run with `cargo test --release -- --ignored timing`).
#[test]
#[ignore]
fn timing_components() {
    let b = FourierBasis::new(0.06, 15);
    let mut q = vec![0.0; b.dim()];
    b.travelling_wave(&mut q, 3, 1.5e-6, 0.1);
    let vw = 800.0;
    let qd = crate::contact::travelling_rate(&b, &q, vw);
    let mut rq = vec![0.0; b.dim()];
    rq[0] = 1.2e-6;
    let rqd = vec![0.0; b.dim()];
    let inp = ContactInputs {
        stator_basis: &b,
        rotor_basis: &b,
        stator_q_m: &q,
        stator_qdot_m_s: &qd,
        rotor_q_m: &rq,
        rotor_qdot_m_s: &rqd,
        rotor_speed_m_s: -0.14,
        wave_speed_m_s: vw,
        precompression_m: 0.0,
    };
    let mut s = ContactSolver::new(
        ContactParameters::usr60_reference(),
        ContactOptions::default(),
        15,
    )
    .unwrap();
    let mut sol = s.new_solution();
    s.solve(&inp, &mut sol).unwrap();
    let n = 200_000;
    let t = std::time::Instant::now();
    for _ in 0..n {
        s.prepare(&inp, &mut sol).unwrap();
    }
    eprintln!(
        "prepare: {:.1} ns",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
    let ctx = Ctx {
        f: &sol.frame,
        p: &sol.polys,
    };
    let sf = SearchFn::Free {
        x0: 0.0,
        xi0: 0.0,
        ec0: 1e-7,
    };
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    for i in 0..n {
        acc += ctx.probe(&sf, 1e-3 + i as f64 * 1e-9).g;
    }
    eprintln!(
        "probe free: {:.1} ns ({acc:e})",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
    let sf = SearchFn::Slip {
        x0: 0.0,
        xi_a: 0.0,
        sigma: 1.0,
        c: 1e-9,
    };
    let t = std::time::Instant::now();
    for i in 0..n {
        acc += ctx.probe(&sf, 1e-3 + i as f64 * 1e-9).g;
    }
    eprintln!(
        "probe slip: {:.1} ns ({acc:e})",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
    let t = std::time::Instant::now();
    for i in 0..n {
        acc += crate::contact::trig::sin_cos(1e-3 + i as f64 * 1e-9).0;
    }
    eprintln!(
        "sin_cos: {:.1} ns ({acc:e})",
        t.elapsed().as_secs_f64() * 1e9 / n as f64
    );
    let frame = sol.frame;
    let polys = sol.polys.clone();
    let ctx = Ctx {
        f: &frame,
        p: &polys,
    };
    let m = 20_000;
    let t = std::time::Instant::now();
    for _ in 0..m {
        s.integrate_slip(ctx, 0.0, 0.0, 3.6e-3, 1.0, 0.2, 1e-9);
    }
    eprintln!(
        "integrate_slip: {:.1} ns",
        t.elapsed().as_secs_f64() * 1e9 / m as f64
    );
    let t = std::time::Instant::now();
    for i in 0..m {
        s.tables.fill(
            frame.k,
            &s.inv_kj,
            0.01 + i as f64 * 1e-12,
            1.8e-3,
            frame.n + frame.nb,
            false,
        );
    }
    eprintln!(
        "tables.fill: {:.1} ns",
        t.elapsed().as_secs_f64() * 1e9 / m as f64
    );
    let t = std::time::Instant::now();
    for _ in 0..m {
        s.tables
            .add_moments(&polys.pres, frame.n, frame.nb, 1.0, &mut s.tmp);
    }
    eprintln!(
        "add_moments: {:.1} ns",
        t.elapsed().as_secs_f64() * 1e9 / m as f64
    );
    let t = std::time::Instant::now();
    for i in 0..m {
        acc += ctx.exp_moment(&polys.pres, 0.01 + i as f64 * 1e-12, 3.6e-3);
    }
    eprintln!(
        "exp_moment: {:.1} ns {acc:e}",
        t.elapsed().as_secs_f64() * 1e9 / m as f64
    );
    let (mm, nn) = s.panel_plan(&frame, 3.6e-3);
    eprintln!("panel plan {mm} x {nn}");
    let t = std::time::Instant::now();
    for _ in 0..m {
        let _ = s.search(ctx, SearchFn::Pressure { x0: 0.0 }, 0.0, 0.06);
    }
    eprintln!(
        "search pressure: {:.1} ns",
        t.elapsed().as_secs_f64() * 1e9 / m as f64
    );
    let t = std::time::Instant::now();
    for _ in 0..m {
        s.solve(&inp, &mut sol).unwrap();
    }
    eprintln!(
        "solve: {:.1} ns, probes {}",
        t.elapsed().as_secs_f64() * 1e9 / m as f64,
        sol.summary.probes
    );
}
