//! No heap allocation per evaluation once the buffers have their working
//! size (counting global allocator; only the test's own thread counts, so
//! the test harness's threads cannot make it fail).
use crate::contact_common;
use contact_common::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use usm::contact::indicators;
use usm::friction::FrictionLaw;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn warm_evaluations_do_not_allocate() {
    COUNTED.with(|c| c.set(true));
    let b = basis(HARMONICS);
    let vw = wave_speed();
    let laws = [
        (FrictionLaw::coulomb(0.2), 0.0),
        (FrictionLaw::coulomb(0.2), 4e-7),
        (FrictionLaw::Slip { mu: 0.2 }, 4e-7),
        (
            FrictionLaw::Smoothed {
                mu0: 0.2,
                a: 0.0,
                alpha: 1e3,
            },
            4e-7,
        ),
    ];
    for (law, theta) in laws {
        let steps = 32;
        let states: Vec<(Vec<f64>, Vec<f64>)> = (0..steps)
            .map(|i| {
                let (mut q, _) = wave(
                    &b,
                    1.5e-6,
                    2.0 * std::f64::consts::PI * i as f64 / steps as f64,
                    vw,
                );
                q[1] += 0.05e-6;
                q[2 * 7] += 0.02e-6;
                let qd = usm::contact::travelling_rate(&b, &q, vw);
                (q, qd)
            })
            .collect();
        let (qr, qrd) = rigid_rotor(&b, 1.1e-6);
        let mut s = solver(law, theta, HARMONICS);
        let mut sol = s.new_solution();
        // An integrator's accepted solution, copied into the trial one.
        let mut accepted = s.new_solution();
        let mut ind = vec![0.0; 512];
        // Warm-up: one period.
        for (q, qd) in &states {
            s.solve(&inputs(&b, &b, q, qd, &qr, &qrd, -0.12, vw, 0.0), &mut sol)
                .unwrap();
            indicators(&sol, &mut ind);
            let _ = sol.signature();
            let _ = sol.stresses_at(0.01);
            accepted.clone_from(&sol);
        }
        let before = ALLOCS.load(Ordering::Relaxed);
        for _ in 0..3 {
            for (q, qd) in &states {
                sol.clone_from(&accepted);
                s.solve(&inputs(&b, &b, q, qd, &qr, &qrd, -0.12, vw, 0.0), &mut sol)
                    .unwrap();
                indicators(&sol, &mut ind);
                let _ = sol.signature();
                let _ = sol.stresses_at(0.01);
                accepted.clone_from(&sol);
            }
        }
        let after = ALLOCS.load(Ordering::Relaxed);
        assert_eq!(
            after - before,
            0,
            "{law:?}: {} allocations in {} warm evaluations",
            after - before,
            3 * steps
        );
    }
}
