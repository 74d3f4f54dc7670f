//! The crane plugins through their exported C functions, as a host calls them.
use std::ffi::{c_char, c_int, CStr};
use std::ptr::null_mut;
use std::sync::Mutex;

use embocon_sdk::ffi::{EmbHandle, EmbSize};

/// Serialises the tests that create simulations: `createSimApp` reads the
/// process-wide environment.
pub static ENV_LOCK: Mutex<()> = Mutex::new(());

/// A loop of handles created through the C ABI: the model library's handles are
/// adopted by the optimizer and the observer.
pub struct AbiLoop {
    pub model: EmbHandle,
    pub opt: EmbHandle,
    pub opt_ctx: EmbHandle,
    pub obs: EmbHandle,
    pub obs_ctx: EmbHandle,
    pub sim: EmbHandle,
    pub u: [f64; 2],
    pub y: [f64; 3],
    pub x: [f64; 6],
    pub p: [f64; 8],
}

impl AbiLoop {
    /// Setup as DESIGN.md's cycle: u0, the first plant sample, x0.
    pub fn new() -> Self {
        // SAFETY: every handle comes from its create function and is used as the C
        // ABI prescribes; arrays have the plugins' sizes.
        unsafe {
            let model = crane_model::createModel();
            let opt = crane_mpc::createOptimizer(crane_model::createModel());
            let obs = crane_ekf::createObserver(crane_model::createModel());
            assert!(!model.is_null() && !opt.is_null() && !obs.is_null());
            let opt_ctx = crane_mpc::initOptContext(opt);
            let obs_ctx = crane_ekf::initObsContext(obs);
            let sim = crane_sim::createSimApp();
            assert!(!sim.is_null(), "createSimApp");
            crane_sim::initSimApp(sim);
            let mut l = AbiLoop {
                model,
                opt,
                opt_ctx,
                obs,
                obs_ctx,
                sim,
                u: [0.0; 2],
                y: [0.0; 3],
                x: [0.0; 6],
                p: [0.0; 8],
            };
            assert_eq!(crane_model::getInitialInputs(model, l.u.as_mut_ptr()), 0);
            assert_eq!(
                crane_sim::makeSimStep(sim, l.u.as_ptr(), l.y.as_mut_ptr(), l.p.as_mut_ptr()),
                0
            );
            assert_eq!(
                crane_model::getInitialState(model, l.u.as_ptr(), l.y.as_ptr(), l.x.as_mut_ptr()),
                0
            );
            l
        }
    }

    /// One cycle: obs, opt (both in place), sim.
    ///
    /// # Real-time
    /// Must not allocate (checked by `allocation.rs`).
    pub fn step(&mut self) {
        // SAFETY: live handles, arrays of the right sizes; in-place updates are
        // allowed by the SDK glue.
        unsafe {
            let x = self.x.as_mut_ptr();
            assert_eq!(
                crane_ekf::makeObsStep(
                    self.obs,
                    self.obs_ctx,
                    self.u.as_ptr(),
                    self.y.as_ptr(),
                    x,
                    x
                ),
                0
            );
            let u = self.u.as_mut_ptr();
            assert_eq!(
                crane_mpc::makeOptStep(self.opt, self.opt_ctx, self.x.as_ptr(), u, u),
                0
            );
            assert_eq!(
                crane_sim::makeSimStep(
                    self.sim,
                    self.u.as_ptr(),
                    self.y.as_mut_ptr(),
                    self.p.as_mut_ptr()
                ),
                0
            );
        }
    }
}

impl Drop for AbiLoop {
    fn drop(&mut self) {
        // SAFETY: each handle is freed once; the optimizer and observer free their
        // adopted models, the host frees only its own.
        unsafe {
            crane_mpc::freeOptContext(self.opt, self.opt_ctx);
            crane_mpc::freeOptimizer(self.opt);
            crane_ekf::freeObsContext(self.obs, self.obs_ctx);
            crane_ekf::freeObserver(self.obs);
            crane_sim::freeSimApp(self.sim);
            crane_model::freeModel(self.model);
        }
    }
}

type NameFn = unsafe extern "C" fn(EmbHandle, c_int, *mut c_char, usize, *mut usize) -> c_int;

fn names(f: NameFn, h: EmbHandle, n: EmbSize) -> Vec<String> {
    (0..n as c_int)
        .map(|i| {
            let mut buf = [0 as c_char; 64];
            let mut req = 0;
            // SAFETY: 64 writable bytes, writable reqlen, live handle.
            let rc = unsafe { f(h, i, buf.as_mut_ptr(), 64, &mut req) };
            assert_eq!(rc, 0);
            // SAFETY: NUL-terminated by the function.
            let s = unsafe { CStr::from_ptr(buf.as_ptr()) }
                .to_str()
                .unwrap()
                .to_string();
            assert_eq!(req, s.len() + 1);
            s
        })
        .collect()
}

#[test]
fn counts_and_names_pass_through_the_adopted_model() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let l = AbiLoop::new();
    // SAFETY: live handles.
    unsafe {
        assert_eq!(
            [
                crane_mpc::getOptModelParameterCount(l.opt),
                crane_mpc::getOptModelStateCount(l.opt),
                crane_mpc::getOptModelInputCount(l.opt),
                crane_mpc::getOptModelOutputCount(l.opt),
                crane_mpc::getOptParameterCount(l.opt),
            ],
            [8, 6, 2, 3, 20]
        );
        assert_eq!(crane_ekf::getObsParameterCount(l.obs), 13);
        assert_eq!(
            [
                crane_sim::getSimParameterCount(l.sim),
                crane_sim::getSimStateCount(l.sim)
            ],
            [8, 6]
        );
        assert_eq!(
            names(crane_mpc::getOptModelStateName, l.opt, 6),
            crane_physics::STATE_NAMES
        );
        assert_eq!(
            names(crane_ekf::getObsModelOutputName, l.obs, 3),
            crane_physics::OUTPUT_NAMES
        );
        assert_eq!(
            names(crane_model::getParameterName, l.model, 8),
            crane_physics::PARAMETER_NAMES
        );
        assert_eq!(
            names(crane_mpc::getOptParameterName, l.opt, 20),
            crane_mpc::PARAMETER_NAMES
        );
        assert_eq!(
            names(crane_ekf::getObsParameterName, l.obs, 13),
            crane_ekf::PARAMETER_NAMES
        );
        let mut alg = [7; 6];
        assert_eq!(crane_mpc::getOptModelStateType(l.opt, alg.as_mut_ptr()), 0);
        assert_eq!(alg, [0; 6]);
    }
}

#[test]
fn a_null_model_handle_is_refused() {
    assert!(crane_mpc::createOptimizer(null_mut()).is_null());
    assert!(crane_ekf::createObserver(null_mut()).is_null());
}

#[test]
fn cloned_contexts_replay_bit_for_bit() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut l = AbiLoop::new();
    for _ in 0..20 {
        l.step();
    }
    // SAFETY: live handles and contexts; arrays of the right sizes.
    unsafe {
        let oc2 = crane_mpc::cloneOptContext(l.opt, l.opt_ctx);
        let bc2 = crane_ekf::cloneObsContext(l.obs, l.obs_ctx);
        assert!(!oc2.is_null() && !bc2.is_null());
        let mut record = Vec::new();
        for _ in 0..40 {
            let (u_in, y_in, x_in) = (l.u, l.y, l.x);
            l.step();
            record.push((u_in, y_in, x_in, l.x, l.u));
        }
        for (u_in, y_in, x_in, x_out, u_out) in record {
            let mut x = [0.0; 6];
            assert_eq!(
                crane_ekf::makeObsStep(
                    l.obs,
                    bc2,
                    u_in.as_ptr(),
                    y_in.as_ptr(),
                    x_in.as_ptr(),
                    x.as_mut_ptr()
                ),
                0
            );
            assert_eq!(x, x_out, "observer replay");
            let mut u = [0.0; 2];
            assert_eq!(
                crane_mpc::makeOptStep(l.opt, oc2, x.as_ptr(), u_in.as_ptr(), u.as_mut_ptr()),
                0
            );
            assert_eq!(u, u_out, "optimizer replay");
        }
        crane_mpc::freeOptContext(l.opt, oc2);
        crane_ekf::freeObsContext(l.obs, bc2);
    }
}

#[test]
fn step_details_return_the_plan_and_the_estimate() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let mut l = AbiLoop::new();
    // SAFETY: live handles; arrays hold `rows * n` values.
    unsafe {
        let mut act: EmbSize = 99;
        assert_eq!(
            crane_mpc::getOptStepDetails(
                l.opt,
                l.opt_ctx,
                5,
                &mut act,
                null_mut(),
                null_mut(),
                null_mut()
            ),
            1,
            "before the first step"
        );
        assert_eq!(act, 0);
        l.step();
        let (mut u, mut y, mut x) = ([f64::NAN; 2 * 30], [f64::NAN; 3 * 30], [f64::NAN; 6 * 30]);
        assert_eq!(
            crane_mpc::getOptStepDetails(
                l.opt,
                l.opt_ctx,
                30,
                &mut act,
                u.as_mut_ptr(),
                y.as_mut_ptr(),
                x.as_mut_ptr()
            ),
            0
        );
        assert_eq!(act, 25, "the default horizon");
        assert_eq!(&u[..2], &l.u, "row 0 is the applied control");
        assert!(
            u[2 * 25..].iter().all(|v| v.is_nan()),
            "only actHor rows written"
        );
        assert_eq!(
            &y[3..6],
            &[x[6], x[8], x[10]],
            "outputs of the predicted states"
        );
        let mut few = [f64::NAN; 2 * 3 + 1];
        assert_eq!(
            crane_mpc::getOptStepDetails(
                l.opt,
                l.opt_ctx,
                3,
                &mut act,
                few.as_mut_ptr(),
                null_mut(),
                null_mut()
            ),
            0
        );
        assert_eq!((act, &few[..6], few[6].is_nan()), (25, &u[..6], true));

        let mut xe = [0.0; 6 * 4];
        let mut ue = [0.0; 2 * 4];
        assert_eq!(
            crane_ekf::getObsStepDetails(
                l.obs,
                l.obs_ctx,
                4,
                &mut act,
                ue.as_mut_ptr(),
                null_mut(),
                xe.as_mut_ptr()
            ),
            0
        );
        assert_eq!(act, 1);
        let mut xt = [0.0; 6];
        assert_eq!(crane_sim::getTrueStates(l.sim, xt.as_mut_ptr()), 0);
        assert!((xe[2] - xt[2]).abs() < 0.01, "estimate {xe:?} vs {xt:?}");
        let u0 = crane_physics::CraneParams::default().holding_input();
        assert_eq!(&ue[..2], &u0, "the controls of the last observer step: u0");
    }
}

#[test]
fn the_plant_reads_its_config_file_and_refuses_a_bad_one() {
    let _env = ENV_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let scratch = Scratch::new("crane-sim-test");
    let dir = &scratch.0;
    let good = dir.join("good.toml");
    let bad = dir.join("bad.toml");
    std::fs::write(&good, "payload_mass = 1.1\ninit_cable_len = 0.8\n").unwrap();
    std::fs::write(&bad, "payload_mass = 1.1\npayload_mas = 2\n").unwrap();
    // SAFETY: handles from createSimApp, freed once; arrays of the plant's sizes.
    unsafe {
        std::env::set_var(crane_sim::CONFIG_ENV, &good);
        let s = crane_sim::createSimApp();
        assert!(!s.is_null());
        let (mut p, mut x) = ([0.0; 8], [0.0; 6]);
        assert_eq!(crane_sim::getTrueParameters(s, p.as_mut_ptr()), 0);
        assert_eq!(p[1], 1.1);
        assert_eq!(crane_sim::getTrueStates(s, x.as_mut_ptr()), 0);
        assert_eq!(x[2], 0.8);
        crane_sim::freeSimApp(s);

        std::env::set_var(crane_sim::CONFIG_ENV, &bad);
        let s = crane_sim::createSimApp();
        assert!(s.is_null(), "a bad file fails createSimApp");
        assert_eq!(crane_sim::getSimStateCount(s), 0);
        assert_eq!(
            crane_sim::makeSimStep(s, [0.0; 2].as_ptr(), [0.0; 3].as_mut_ptr(), p.as_mut_ptr()),
            -4
        );
        std::env::remove_var(crane_sim::CONFIG_ENV);
    }
}

/// A scratch folder of this process, removed when dropped (also when the test fails).
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
