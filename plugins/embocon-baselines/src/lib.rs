//! What the generic baselines `libembocon_nmpc.so` and `libembocon_ekf.so` share.
//!
//! - [`discrete`]: the discretisation of any model's ODE, `x⁺ = F(x, u)`, by RK4 with
//!   substeps through the model's `getDerivatives`, with the integral of the model's
//!   objective (its Lagrange term) alongside, and finite-difference Jacobians of both.
//! - [`measurement`]: how an observer computes the outputs of any model: the model's
//!   `getOutputs` extension, or outputs named after states (`cart_pos_meas` measures
//!   `cart_pos`).
//! - [`boxqp`]: the allocation-free box-constrained QP solver of the crane MPC, the same
//!   source file.
//!
//! Everything here allocates in its constructor only.
#![deny(missing_docs)]
#![forbid(unsafe_code)]
// Numerical kernels read best with explicit indices.
#![allow(clippy::needless_range_loop)]

#[path = "../../crane-mpc/src/boxqp.rs"]
pub mod boxqp;
pub mod discrete;
pub mod measurement;

pub use discrete::{Discretizer, Ode};
