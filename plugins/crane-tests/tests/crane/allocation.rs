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

#[test]
fn a_new_cart_setpoint_through_set_opt_parameter_allocates_nothing() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut l = AbiLoop::new();
    for _ in 0..200 {
        l.step();
    }
    // As a scenario event hands it: the whole vector, the defaults with the cart setpoint
    // moved from 1.0 to 0.5 m.
    let mut p = crane_mpc::MpcConfig::default().to_array();
    p[3] = 0.5;
    // SAFETY: live handles; 20 readable doubles.
    let (n, rc) = calls_in(|| unsafe { crane_mpc::setOptParameter(l.opt, l.opt_ctx, p.as_ptr()) });
    assert_eq!(rc, 0);
    assert_eq!(
        n, 0,
        "allocator calls in setOptParameter for a new cart setpoint"
    );
    let (n, ()) = calls_in(|| {
        for _ in 0..400 {
            l.step();
        }
    });
    assert_eq!(n, 0, "allocator calls in the 400 cycles after it");
    let mut xt = [0.0; 6];
    // SAFETY: live handle, six writable doubles.
    unsafe { crane_sim::getTrueStates(l.sim, xt.as_mut_ptr()) };
    assert!(
        (xt[0] - 0.5).abs() < 0.01,
        "the cart follows to 0.5 m: {xt:?}"
    );
    // The control: a new cable setpoint rebuilds the QP, and that allocates.
    p[4] = 1.2;
    // SAFETY: as above.
    let (n, rc) = calls_in(|| unsafe { crane_mpc::setOptParameter(l.opt, l.opt_ctx, p.as_ptr()) });
    assert_eq!(rc, 0);
    assert!(n > 0, "a rebuild allocates, and the counter sees it");
}
