//! The step functions allocate nothing: Rust's allocator and the C `malloc` are
//! both counted (see `malloc_count.rs`).
use std::ptr::null_mut;

use crate::abi::{AbiLoop, ENV_LOCK};
use crate::malloc_count::calls_in;

#[test]
fn a_closed_loop_through_the_c_abi_allocates_nothing_per_step() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let (setup, mut l) = calls_in(AbiLoop::new);
    assert!(setup > 0, "setup allocates (the QP)");
    let (mut u, mut y, mut x, mut xt) = ([0.0; 50], [0.0; 75], [0.0; 150], [0.0; 6]);
    let mut act = 0;
    // from the very first step: cold warm start, active bounds, max_iter reached
    let (n, ()) = calls_in(|| {
        for _ in 0..400 {
            l.step();
            // SAFETY: live handles; arrays hold 25 rows.
            unsafe {
                crane_mpc::getOptStepDetails(
                    l.opt,
                    l.opt_ctx,
                    25,
                    &mut act,
                    u.as_mut_ptr(),
                    y.as_mut_ptr(),
                    x.as_mut_ptr(),
                );
                crane_ekf::getObsStepDetails(
                    l.obs,
                    l.obs_ctx,
                    1,
                    &mut act,
                    null_mut(),
                    null_mut(),
                    x.as_mut_ptr(),
                );
                crane_sim::getTrueStates(l.sim, xt.as_mut_ptr());
            }
        }
    });
    assert_eq!(
        n, 0,
        "allocator calls in 400 cycles (makeObsStep, makeOptStep, makeSimStep, details)"
    );
    // the loop did its job meanwhile
    assert!(
        (xt[0] - 1.0).abs() < 0.01 && (xt[2] - 1.5).abs() < 0.01,
        "{xt:?}"
    );
}
