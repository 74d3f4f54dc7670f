//! The setters a scenario event can call, named as the run file's keys name them.

use crate::guard::Arg;

/// The parameter vector an event sets, named as the run file's keys name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Setter {
    /// `optimizer.parameters`: `setOptParameter`.
    OptimizerParameters,
    /// `observer.parameters`: `setObsParameter`.
    ObserverParameters,
    /// `optimizer.model.parameters` (and `free`): `setOptModelParameter`.
    OptimizerModel,
    /// `observer.model.parameters` (and `free`): `setObsModelParameter`.
    ObserverModel,
}

impl Setter {
    /// All setters, in [`Setter::code`] order.
    pub const ALL: [Setter; 4] = [
        Setter::OptimizerParameters,
        Setter::ObserverParameters,
        Setter::OptimizerModel,
        Setter::ObserverModel,
    ];

    /// The run-file key: `optimizer.parameters`, `observer.model.parameters`, ...
    pub fn key(self) -> &'static str {
        match self {
            Setter::OptimizerParameters => "optimizer.parameters",
            Setter::ObserverParameters => "observer.parameters",
            Setter::OptimizerModel => "optimizer.model.parameters",
            Setter::ObserverModel => "observer.model.parameters",
        }
    }

    /// The C function.
    pub fn function(self) -> &'static str {
        match self {
            Setter::OptimizerParameters => "setOptParameter",
            Setter::ObserverParameters => "setObsParameter",
            Setter::OptimizerModel => "setOptModelParameter",
            Setter::ObserverModel => "setObsModelParameter",
        }
    }

    /// The plugin role that implements it.
    pub fn role(self) -> &'static str {
        match self {
            Setter::OptimizerParameters | Setter::OptimizerModel => "optimizer",
            Setter::ObserverParameters | Setter::ObserverModel => "observer",
        }
    }

    /// Whether it sets model parameters (with `p_flag`).
    pub fn is_model(self) -> bool {
        matches!(self, Setter::OptimizerModel | Setter::ObserverModel)
    }

    /// 0..=3, the index into [`Setter::ALL`].
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The values argument, for guard-zone messages.
    pub(crate) fn arg(self) -> Arg {
        if self.is_model() {
            Arg::new("p", "np")
        } else {
            Arg::new("optp", "n_optp")
        }
    }
}
