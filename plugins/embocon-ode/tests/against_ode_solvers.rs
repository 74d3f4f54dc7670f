//! The integrator against `ode_solvers`' Dopri5 (outside the real-time path), and the reason
//! it exists: counted with a counting global allocator, `ode_solvers` allocates while it
//! integrates (it stores every step), ours does not.

use std::alloc::{GlobalAlloc, Layout, System as Sys};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use embocon_ode::{Dopri5, Stop, System};

struct Counting;
static ON: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ON.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract, forwarded.
        unsafe { Sys.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: the caller's contract, forwarded.
        unsafe { Sys.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ON.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract, forwarded.
        unsafe { Sys.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` (tests in this file run one at a time: see `main` note below).
fn allocations<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let a = ALLOCS.load(Ordering::Relaxed);
    ON.store(true, Ordering::Relaxed);
    let r = f();
    ON.store(false, Ordering::Relaxed);
    (r, ALLOCS.load(Ordering::Relaxed) - a)
}

/// Van der Pol, mu = 1: nonlinear, with no closed form.
struct VdP;

impl System for VdP {
    type Error = ();
    fn derivatives(&mut self, _t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), ()> {
        dx[0] = x[1];
        dx[1] = (1.0 - x[0] * x[0]) * x[1] - x[0];
        Ok(())
    }
    fn indicators(&mut self, _t: f64, _x: &[f64], _z: &mut [f64]) -> Result<(), ()> {
        Ok(())
    }
    fn accepted(&mut self, _t: f64, _x: &[f64]) -> Result<bool, ()> {
        Ok(false)
    }
}

type State = ode_solvers::Vector2<f64>;

struct VdPRef;

impl ode_solvers::System<f64, State> for VdPRef {
    fn system(&self, _t: f64, y: &State, dy: &mut State) {
        dy[0] = y[1];
        dy[1] = (1.0 - y[0] * y[0]) * y[1] - y[0];
    }
}

#[test]
fn agrees_with_ode_solvers_and_allocates_nothing_while_ode_solvers_does() {
    // ode_solvers, outside any real-time path: 10 s of Van der Pol.
    let (reference, theirs) = allocations(|| {
        let mut s =
            ode_solvers::Dopri5::new(VdPRef, 0.0, 10.0, 0.01, State::new(2.0, 0.0), 1e-11, 1e-12);
        s.integrate().expect("ode_solvers integrates");
        let y = *s.y_out().last().expect("a last point");
        (y[0], y[1])
    });
    // Ours, in 1000 sample periods of 10 ms, as a plant advances.
    let mut d = Dopri5::new(2, 0, 1e-11, 1e-12);
    let (mut t, mut x) = (0.0, [2.0, 0.0]);
    let ((), ours) = allocations(|| {
        for k in 1..=1000 {
            let stop = d
                .advance(&mut VdP, &mut t, &mut x, 0.01 * k as f64)
                .unwrap();
            assert_eq!(stop, Stop::End);
        }
    });
    assert_eq!(ours, 0, "the integrator allocated {ours} times");
    eprintln!("allocations while integrating: ode_solvers {theirs}, ours {ours}");
    assert!(
        theirs > 0,
        "the reason for our own integrator: ode_solvers allocates ({theirs})"
    );
    assert!((t - 10.0).abs() < 1e-12);
    assert!((x[0] - reference.0).abs() < 1e-7, "{x:?} vs {reference:?}");
    assert!((x[1] - reference.1).abs() < 1e-7, "{x:?} vs {reference:?}");
}
