//! The measurement model `y = h(x, u)` of any model.
//!
//! The EMBOCON Model interface says how many outputs a model has, not how they depend on
//! the state. In this order:
//! 1. the model's `getOutputs(model, x, u, y)` extension (`EMBOCON_Extensions.h`);
//! 2. otherwise each output names the state it measures: exactly, or with the suffix
//!    `_meas` (`cart_pos_meas` measures `cart_pos`), the convention the plots use.
//!
//! A model with neither is refused, naming the outputs that map to no state.

use embocon_sdk::{BoundModel, ErrorCode};

/// How the outputs are computed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Measurement {
    /// By the model's `getOutputs`.
    Function,
    /// Output `j` is state `states[j]`.
    States(Vec<usize>),
}

impl Measurement {
    /// The measurement model of `model`; `Err` names the outputs that map to no state.
    pub fn of(model: &BoundModel) -> Result<Self, String> {
        if model.has_outputs() {
            return Ok(Measurement::Function);
        }
        Self::by_names(model.state_names(), model.output_names())
    }

    /// Outputs matched to states by name.
    pub fn by_names(states: &[String], outputs: &[String]) -> Result<Self, String> {
        let mut map = Vec::with_capacity(outputs.len());
        let mut unmapped = Vec::new();
        for y in outputs {
            let base = y.strip_suffix("_meas").unwrap_or(y);
            match states.iter().position(|s| s == y || s == base) {
                Some(i) => map.push(i),
                None => unmapped.push(y.as_str()),
            }
        }
        if unmapped.is_empty() {
            Ok(Measurement::States(map))
        } else {
            Err(format!(
                "no measurement model for the outputs {}: the model exports no getOutputs (EMBOCON_Extensions.h) and these names match no state (exactly or as <state>_meas)",
                unmapped.join(", ")
            ))
        }
    }

    /// `y = h(x, u)`.
    ///
    /// # Real-time
    /// No allocation; one call of the model's `getOutputs`, or copies.
    pub fn eval(
        &self,
        model: &BoundModel,
        x: &[f64],
        u: &[f64],
        y: &mut [f64],
    ) -> Result<(), ErrorCode> {
        match self {
            Measurement::Function => {
                y.fill(f64::NAN);
                model.outputs(x, u, y)?;
                if y.iter().all(|v| v.is_finite()) {
                    Ok(())
                } else {
                    Err(ErrorCode::NUMERICAL)
                }
            }
            Measurement::States(map) => {
                for (yj, &i) in y.iter_mut().zip(map) {
                    *yj = x[i];
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn outputs_map_by_suffix_or_exact_name_and_the_rest_is_named() {
        let states = s(&["cart_pos", "cart_vel", "swing"]);
        assert_eq!(
            Measurement::by_names(&states, &s(&["cart_pos_meas", "swing"])),
            Ok(Measurement::States(vec![0, 2]))
        );
        let e = Measurement::by_names(&states, &s(&["cart_pos_meas", "force", "y_2"])).unwrap_err();
        assert!(e.contains("the outputs force, y_2:"), "{e}");
    }
}
