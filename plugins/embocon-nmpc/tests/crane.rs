//! The NMPC on the crane model (`crane-model`'s C functions, as `libcrane_model.so`
//! exports them): from rest to the setpoint in closed loop on the same model.

use std::ffi::{c_int, c_uint};
use std::ptr;

use embocon_nmpc as nmpc;
use embocon_sdk::ffi::bound::EmbModelFns;

fn fns() -> EmbModelFns {
    EmbModelFns {
        version: 1,
        size: std::mem::size_of::<EmbModelFns>() as c_uint,
        freeModel: Some(crane_model::freeModel),
        getParameterCount: Some(crane_model::getParameterCount),
        getStateCount: Some(crane_model::getStateCount),
        getInputCount: Some(crane_model::getInputCount),
        getOutputCount: Some(crane_model::getOutputCount),
        getStateType: Some(crane_model::getStateType),
        setParameter: Some(crane_model::setParameter),
        getInitialInputs: Some(crane_model::getInitialInputs),
        getInitialState: Some(crane_model::getInitialState),
        getDerivatives: Some(crane_model::getDerivatives),
        getParameterName: Some(crane_model::getParameterName),
        getStateName: Some(crane_model::getStateName),
        getInputName: Some(crane_model::getInputName),
        getOutputName: Some(crane_model::getOutputName),
        getOutputs: Some(crane_model::getOutputs),
    }
}

fn names(h: *mut std::ffi::c_void) -> Vec<String> {
    // SAFETY: a live bound handle; 64-byte buffers.
    unsafe {
        let n = nmpc::getOptParameterCount(h) as usize;
        (0..n)
            .map(|i| {
                let mut buf = [0 as std::ffi::c_char; 64];
                let mut req = 0;
                nmpc::getOptParameterName(h, i as c_int, buf.as_mut_ptr(), 64, &mut req);
                std::ffi::CStr::from_ptr(buf.as_ptr())
                    .to_string_lossy()
                    .into_owned()
            })
            .collect()
    }
}

type H = *mut std::ffi::c_void;

/// A bound NMPC with the crane MPC's weights and the `extra` settings: (handle, context,
/// model).
fn crane_nmpc(extra: &[(&str, f64)]) -> (H, H, H) {
    let model = crane_model::createModel();
    let h = nmpc::createOptimizer(model);
    // SAFETY: the handle, table and model belong together; arrays sized by the counts.
    unsafe {
        assert_eq!(nmpc::embocon_bind_model(h, &fns(), model), 0);
        let c = nmpc::initOptContext(h);
        let names = names(h);
        let mut p = vec![0.0; names.len()];
        assert_eq!(nmpc::getOptParameterDefaults(h, p.as_mut_ptr()), 0);
        let mut set = |n: &str, v: f64| {
            let i = names
                .iter()
                .position(|x| x == n)
                .unwrap_or_else(|| panic!("{n}"));
            p[i] = v;
        };
        for (n, v) in [
            ("horizon", 25.0),
            ("substeps", 4.0),
            ("xref.cart_pos", 1.0),
            ("xref.cable_len", 1.5),
            ("q.cart_pos", 20.0),
            ("q.cable_len", 20.0),
            ("q.swing", 100.0),
            ("q.swing_rate", 10.0),
            // the terminal weight stands in for the Riccati cost-to-go of the crane's own MPC
            ("qf.cart_pos", 2000.0),
            ("qf.cart_vel", 100.0),
            ("qf.cable_len", 2000.0),
            ("qf.cable_rate", 100.0),
            ("qf.swing", 10000.0),
            ("qf.swing_rate", 1000.0),
            ("uref.u_winch", -0.4905),
            ("umin.u_cart", -1.0),
            ("umax.u_cart", 1.0),
            ("umin.u_winch", -1.0),
            ("umax.u_winch", 1.0),
        ] {
            set(n, v);
        }
        for &(n, v) in extra {
            set(n, v);
        }
        assert_eq!(nmpc::setOptParameter(h, c, p.as_ptr()), 0);
        (h, c, model)
    }
}

/// One sample of the plant: the model itself, RK4 with 10 substeps.
fn plant(model: H, x: &mut [f64; 6], u: &[f64; 2]) {
    let mut dx = [0.0; 6];
    for _ in 0..10 {
        let h = 0.002;
        let mut ks = [[0.0; 6]; 4];
        let mut xt = *x;
        for (s, ks_s) in ks.iter_mut().enumerate() {
            // SAFETY: nx, nu readable, nx writable; the objective may be NULL.
            unsafe {
                crane_model::getDerivatives(
                    model,
                    xt.as_ptr(),
                    u.as_ptr(),
                    dx.as_mut_ptr(),
                    ptr::null_mut(),
                )
            };
            *ks_s = dx;
            let w = if s == 2 { h } else { h / 2.0 };
            for i in 0..6 {
                xt[i] = x[i] + w * dx[i];
            }
        }
        for i in 0..6 {
            x[i] += h / 6.0 * (ks[0][i] + 2.0 * ks[1][i] + 2.0 * ks[2][i] + ks[3][i]);
        }
    }
}

fn step(h: H, c: H, x: &[f64; 6], u: &[f64; 2]) -> [f64; 2] {
    let mut un = [0.0; 2];
    // SAFETY: a live handle and context; nx, nu readable, nu writable.
    let rc = unsafe { nmpc::makeOptStep(h, c, x.as_ptr(), u.as_ptr(), un.as_mut_ptr()) };
    assert_eq!(rc, 0);
    un
}

fn free(h: H, c: H) {
    // SAFETY: freed once, context first; the optimizer frees its model.
    unsafe {
        nmpc::freeOptContext(h, c);
        nmpc::freeOptimizer(h);
    }
}

#[test]
fn the_crane_reaches_its_setpoint() {
    let (h, c, model) = crane_nmpc(&[]);
    let (mut x, mut u) = ([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], [0.0, -0.4905]);
    for _ in 0..500 {
        u = step(h, c, &x, &u);
        plant(model, &mut x, &u);
    }
    assert!(
        (x[0] - 1.0).abs() < 0.01 && (x[2] - 1.5).abs() < 0.01 && x[4].abs() < 0.01,
        "{x:?}"
    );
    free(h, c);
}

/// The shifted warm start lets one Gauss-Newton step per sample track the converged
/// solution: along the same closed loop, the real-time iteration's move stays close to that
/// of an optimizer that iterates to convergence at every sample.
#[test]
fn the_real_time_iteration_tracks_the_converged_solution() {
    let (h, c, model) = crane_nmpc(&[]);
    let (hc, cc, _) = crane_nmpc(&[("max_sqp_iter", 20.0)]);
    let (mut x, mut u) = ([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], [0.0, -0.4905]);
    let mut worst: f64 = 0.0;
    for k in 0..100 {
        let rti = step(h, c, &x, &u);
        let conv = step(hc, cc, &x, &u);
        if k >= 5 {
            worst = worst
                .max((rti[0] - conv[0]).abs())
                .max((rti[1] - conv[1]).abs());
        }
        u = rti;
        plant(model, &mut x, &u);
    }
    // about 0.07 here (while the active set changes); 0.24 without the shift
    assert!(
        worst < 0.12,
        "the real-time iteration's move is {worst} from the converged one"
    );
    free(h, c);
    free(hc, cc);
}
