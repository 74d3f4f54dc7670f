//! `modelDescription.xml`, read with `fmi-schema`, in one shape for FMI 2.0 and 3.0.

use fmi_schema::fmi3::{AbstractVariableTrait, ArrayableVariableTrait};
use fmi_schema::traits::FmiModelDescription;

/// The FMI version.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Version {
    /// FMI 2.0.
    Fmi2,
    /// FMI 3.0.
    Fmi3,
}

/// A variable's type, as far as the adapter cares.
#[derive(Clone, Debug, PartialEq)]
pub enum Type {
    /// `Real` (FMI 2) or `Float64` (FMI 3).
    Real,
    /// `UInt64` (FMI 3): the type of structural parameters.
    UInt64,
    /// Anything else, by its element name.
    Other(&'static str),
}

/// Causality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    /// `parameter`.
    Parameter,
    /// `structuralParameter` (FMI 3).
    StructuralParameter,
    /// `calculatedParameter`.
    CalculatedParameter,
    /// `input`.
    Input,
    /// `output`.
    Output,
    /// `local`.
    Local,
    /// `independent`: the time.
    Independent,
}

impl Causality {
    /// The causality as the FMI schema spells it, after an article (`an output`).
    pub fn with_article(self) -> &'static str {
        match self {
            Causality::Parameter => "a parameter",
            Causality::StructuralParameter => "a structural parameter",
            Causality::CalculatedParameter => "a calculated parameter",
            Causality::Input => "an input",
            Causality::Output => "an output",
            Causality::Local => "a local variable",
            Causality::Independent => "the independent variable",
        }
    }
}

/// Variability.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    /// `constant`.
    Constant,
    /// `fixed`.
    Fixed,
    /// `tunable`.
    Tunable,
    /// `discrete`.
    Discrete,
    /// `continuous`.
    Continuous,
}

/// One dimension of an FMI 3 array.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    /// A fixed size.
    Fixed(u64),
    /// The size is the value of this `UInt64` variable (a constant or a structural
    /// parameter).
    Ref(u32),
}

/// A model variable.
#[derive(Clone, Debug)]
pub struct Var {
    /// Its name.
    pub name: String,
    /// Its value reference.
    pub vr: u32,
    /// Its type.
    pub ty: Type,
    /// Its causality.
    pub causality: Causality,
    /// Its variability.
    pub variability: Variability,
    /// Its dimensions (empty: a scalar).
    pub dims: Vec<Dim>,
    /// Its start values (several for an array), if given.
    pub start: Vec<f64>,
}

/// An interface (ModelExchange or CoSimulation element).
#[derive(Clone, Debug)]
pub struct Interface {
    /// `modelIdentifier`: the binary's file name without `.so`.
    pub identifier: String,
    /// `canBeInstantiatedOnlyOncePerProcess`.
    pub once_per_process: bool,
}

impl Interface {
    fn new(identifier: &str, once: Option<bool>) -> Interface {
        Interface {
            identifier: identifier.to_string(),
            once_per_process: once.unwrap_or(false),
        }
    }
}

/// What the adapter needs from `modelDescription.xml`.
#[derive(Clone, Debug)]
pub struct Description {
    /// FMI 2.0 or 3.0.
    pub version: Version,
    /// `modelName`.
    pub model_name: String,
    /// `guid` (FMI 2) or `instantiationToken` (FMI 3).
    pub token: String,
    /// The ModelExchange interface, if any.
    pub model_exchange: Option<Interface>,
    /// The CoSimulation interface, if any.
    pub co_simulation: Option<Interface>,
    /// Every model variable, in the file's order.
    pub vars: Vec<Var>,
    /// Indices into `vars` of the continuous states, in the order of the derivatives
    /// (ModelStructure `Derivatives` in FMI 2, `ContinuousStateDerivative` in FMI 3).
    pub states: Vec<usize>,
    /// Indices into `vars` of the derivatives, in the same order.
    pub derivatives: Vec<usize>,
    /// Event indicators declared (FMI 2 `numberOfEventIndicators`, FMI 3 the number of
    /// `EventIndicator` elements).
    pub event_indicators: usize,
    /// DefaultExperiment `startTime` (0 if absent).
    pub start_time: f64,
    /// DefaultExperiment `tolerance`.
    pub tolerance: Option<f64>,
    /// DefaultExperiment `stepSize`.
    pub step_size: Option<f64>,
    /// FMI 3 `needsCompletedIntegratorStep="true"`: model exchange must report every
    /// completed integrator step (FMI 2 cannot ask: there it is the default).
    pub needs_completed_step: bool,
}

impl Description {
    /// Parses the text of `modelDescription.xml`. Errors are one line.
    pub fn parse(xml: &str) -> Result<Description, String> {
        let min: fmi_schema::minimal::MinModelDescription =
            fmi_schema::deserialize(xml).map_err(|e| one_line(&e.to_string()))?;
        let version = min.version_string().trim().to_string();
        if version.starts_with("2.") {
            fmi2(xml)
        } else if version.starts_with("3.") {
            fmi3(xml)
        } else {
            Err(format!(
                "FMI version {version:?} is not supported (FMI 2.0 and 3.0 are)"
            ))
        }
    }

    /// The variable called `name`.
    pub fn var(&self, name: &str) -> Option<usize> {
        self.vars.iter().position(|v| v.name == name)
    }

    /// The variable with value reference `vr` (FMI 3 names states and dimensions by it).
    pub fn by_vr(&self, vr: u32) -> Option<usize> {
        self.vars.iter().position(|v| v.vr == vr)
    }
}

/// The common part of both versions' [`Description`]: interfaces and DefaultExperiment
/// have the same attribute names in FMI 2.0 and 3.0.
macro_rules! description {
    ($md:ident, $version:expr, $token:ident, $vars:ident, $states:ident, $derivatives:ident, $nz:expr) => {{
        let de = $md.default_experiment.as_ref();
        let iface = |id: &String, once: Option<bool>| Interface::new(id, once);
        Description {
            version: $version,
            model_name: $md.model_name.clone(),
            token: $md.$token.clone(),
            model_exchange: $md.model_exchange.as_ref().map(|m| {
                iface(
                    &m.model_identifier,
                    m.can_be_instantiated_only_once_per_process,
                )
            }),
            co_simulation: $md.co_simulation.as_ref().map(|m| {
                iface(
                    &m.model_identifier,
                    m.can_be_instantiated_only_once_per_process,
                )
            }),
            vars: $vars,
            states: $states,
            derivatives: $derivatives,
            event_indicators: $nz,
            start_time: de.and_then(|d| d.start_time).unwrap_or(0.0),
            tolerance: de.and_then(|d| d.tolerance),
            step_size: de.and_then(|d| d.step_size),
            needs_completed_step: false,
        }
    }};
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn fmi2(xml: &str) -> Result<Description, String> {
    use fmi_schema::fmi2 as f;
    let xml = crate::schema::prepare(xml, Version::Fmi2).xml;
    let md: f::Fmi2ModelDescription = fmi_schema::deserialize(&xml)
        .map_err(|e| one_line(&format!("modelDescription.xml: {e}")))?;
    let vars: Vec<Var> = md
        .model_variables
        .variables
        .iter()
        .map(|v| {
            let (ty, start) = match &v.elem {
                f::ScalarVariableElement::Real(r) => (Type::Real, r.start.into_iter().collect()),
                f::ScalarVariableElement::Integer(_) => (Type::Other("Integer"), vec![]),
                f::ScalarVariableElement::Boolean(_) => (Type::Other("Boolean"), vec![]),
                f::ScalarVariableElement::String => (Type::Other("String"), vec![]),
                f::ScalarVariableElement::Enumeration => (Type::Other("Enumeration"), vec![]),
            };
            Var {
                name: v.name.clone(),
                vr: v.value_reference,
                ty,
                causality: match v.causality {
                    f::Causality::Parameter => Causality::Parameter,
                    f::Causality::CalculatedParameter => Causality::CalculatedParameter,
                    f::Causality::Input => Causality::Input,
                    f::Causality::Output => Causality::Output,
                    f::Causality::Independent => Causality::Independent,
                    _ => Causality::Local,
                },
                variability: match v.variability.unwrap_or_default() {
                    f::Variability::Constant => Variability::Constant,
                    f::Variability::Fixed => Variability::Fixed,
                    f::Variability::Tunable => Variability::Tunable,
                    f::Variability::Discrete => Variability::Discrete,
                    f::Variability::Continuous => Variability::Continuous,
                },
                dims: vec![],
                start,
            }
        })
        .collect();
    let mut states = Vec::new();
    let mut derivatives = Vec::new();
    for u in &md.model_structure.derivatives.unknowns {
        let d = (u.index as usize)
            .checked_sub(1)
            .filter(|&i| i < vars.len())
            .ok_or_else(|| {
                format!(
                    "ModelStructure names variable index {} that does not exist",
                    u.index
                )
            })?;
        let state = match &md.model_variables.variables[d].elem {
            f::ScalarVariableElement::Real(r) => r.derivative,
            _ => None,
        }
        .and_then(|i| (i as usize).checked_sub(1))
        .filter(|&i| i < vars.len())
        .ok_or_else(|| {
            format!(
                "derivative {} has no derivative attribute naming its state",
                vars[d].name
            )
        })?;
        derivatives.push(d);
        states.push(state);
    }
    Ok(description!(
        md,
        Version::Fmi2,
        guid,
        vars,
        states,
        derivatives,
        md.num_event_indicators()
    ))
}

fn fmi3(xml: &str) -> Result<Description, String> {
    use fmi_schema::fmi3 as f;
    let prepared = crate::schema::prepare(xml, Version::Fmi3);
    let md: f::Fmi3ModelDescription = fmi_schema::deserialize(&prepared.xml)
        .map_err(|e| one_line(&format!("modelDescription.xml: {e}")))?;
    let mut vars = Vec::new();
    let mut derivative_of: Vec<Option<u32>> = Vec::new();
    for v in &md.model_variables.variables {
        let (ty, start, dims, der): (Type, Vec<f64>, &[fmi_schema::fmi3::Dimension], Option<u32>) =
            match v {
                f::Variable::Float64(x) => (
                    Type::Real,
                    x.start.as_ref().map(|s| s.0.clone()).unwrap_or_default(),
                    x.dimensions(),
                    x.derivative(),
                ),
                f::Variable::UInt64(x) => (
                    Type::UInt64,
                    x.start
                        .as_ref()
                        .map(|s| s.0.iter().map(|&n| n as f64).collect())
                        .unwrap_or_default(),
                    x.dimensions(),
                    None,
                ),
                other => (Type::Other(type_name(other)), vec![], &[], None),
            };
        let a: &dyn AbstractVariableTrait = abstract_of(v);
        // Read under another element name (an Enumeration as Int64): its own type.
        let ty = match prepared.renamed.iter().find(|(n, _)| n == a.name()) {
            Some((_, element)) => Type::Other(element),
            None => ty,
        };
        vars.push(Var {
            name: a.name().to_string(),
            vr: a.value_reference(),
            ty,
            causality: match a.causality() {
                f::Causality::Parameter => Causality::Parameter,
                f::Causality::StructuralParameter => Causality::StructuralParameter,
                f::Causality::CalculatedParameter => Causality::CalculatedParameter,
                f::Causality::Input => Causality::Input,
                f::Causality::Output => Causality::Output,
                f::Causality::Independent => Causality::Independent,
                _ => Causality::Local,
            },
            variability: match a.variability() {
                f::Variability::Constant => Variability::Constant,
                f::Variability::Fixed => Variability::Fixed,
                f::Variability::Tunable => Variability::Tunable,
                f::Variability::Discrete => Variability::Discrete,
                f::Variability::Continuous => Variability::Continuous,
            },
            dims: dims
                .iter()
                .map(|d| match d {
                    f::Dimension::Fixed(n) => Dim::Fixed(*n),
                    f::Dimension::Variable(vr) => Dim::Ref(*vr),
                })
                .collect(),
            start,
        });
        derivative_of.push(der);
    }
    let by_vr = |vr: u32| vars.iter().position(|v: &Var| v.vr == vr);
    let mut states = Vec::new();
    let mut derivatives = Vec::new();
    let mut event_indicators = 0;
    for u in &md.model_structure.unknowns {
        match u {
            f::VariableDependency::ContinuousStateDerivative(d) => {
                let di = by_vr(d.value_reference).ok_or_else(|| {
                    format!(
                        "ModelStructure names value reference {} that no variable has",
                        d.value_reference
                    )
                })?;
                let si = derivative_of[di].and_then(by_vr).ok_or_else(|| {
                    format!(
                        "derivative {} has no derivative attribute naming its state",
                        vars[di].name
                    )
                })?;
                derivatives.push(di);
                states.push(si);
            }
            f::VariableDependency::EventIndicator(_) => event_indicators += 1,
            _ => {}
        }
    }
    let needs_completed_step = md
        .model_exchange
        .as_ref()
        .and_then(|m| m.needs_completed_integrator_step)
        .unwrap_or(false);
    Ok(Description {
        needs_completed_step,
        ..description!(
            md,
            Version::Fmi3,
            instantiation_token,
            vars,
            states,
            derivatives,
            event_indicators
        )
    })
}

fn type_name(v: &fmi_schema::fmi3::Variable) -> &'static str {
    use fmi_schema::fmi3::Variable as V;
    match v {
        V::Int8(_) => "Int8",
        V::UInt8(_) => "UInt8",
        V::Int16(_) => "Int16",
        V::UInt16(_) => "UInt16",
        V::Int32(_) => "Int32",
        V::UInt32(_) => "UInt32",
        V::Int64(_) => "Int64",
        V::UInt64(_) => "UInt64",
        V::Float32(_) => "Float32",
        V::Float64(_) => "Float64",
        V::Boolean(_) => "Boolean",
        V::String(_) => "String",
        V::Binary(_) => "Binary",
        V::Clock(_) => "Clock",
    }
}

fn abstract_of(v: &fmi_schema::fmi3::Variable) -> &dyn AbstractVariableTrait {
    use fmi_schema::fmi3::Variable as V;
    match v {
        V::Int8(x) => x,
        V::UInt8(x) => x,
        V::Int16(x) => x,
        V::UInt16(x) => x,
        V::Int32(x) => x,
        V::UInt32(x) => x,
        V::Int64(x) => x,
        V::UInt64(x) => x,
        V::Float32(x) => x,
        V::Float64(x) => x,
        V::Boolean(x) => x,
        V::String(x) => x,
        V::Binary(x) => x,
        V::Clock(x) => x,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A test FMU's description with every optional attribute of the schema added, as
    /// `tests/build.rs` makes `lin3_attrs.fmu` and `di2_attrs.fmu`.
    fn with_every_attribute(base: &str, start: &str, types: &str, vars: &str) -> String {
        let out = base
            .replacen(
                start,
                &format!(
                    "{}{start}",
                    include_str!("../../../tests/fmu/attrs/model_attrs.txt")
                ),
                1,
            )
            .replacen(
                "  <DefaultExperiment",
                &format!("{types}  <DefaultExperiment"),
                1,
            )
            .replacen(
                "  </ModelVariables>",
                &format!("{vars}  </ModelVariables>"),
                1,
            );
        assert_ne!(out, base);
        out
    }

    #[test]
    fn fmi3_every_optional_attribute_of_every_variable_type_is_accepted() {
        let xml = with_every_attribute(
            include_str!("../../../tests/fmu/lin3/modelDescription.xml"),
            "description=\"Linear",
            include_str!("../../../tests/fmu/attrs/fmi3_types.xml"),
            include_str!("../../../tests/fmu/attrs/fmi3_variables.xml"),
        );
        let d = Description::parse(&xml).unwrap_or_else(|e| panic!("{e}"));
        let ty = |n: &str| {
            d.vars[d.var(n).unwrap_or_else(|| panic!("no {n}"))]
                .ty
                .clone()
        };
        assert_eq!(ty("all_Float64"), Type::Real);
        assert_eq!(ty("all_UInt64"), Type::UInt64);
        assert_eq!(ty("all_Enumeration"), Type::Other("Enumeration"));
        assert_eq!(ty("all_Clock"), Type::Other("Clock"));
        assert_eq!(ty("all_Binary"), Type::Other("Binary"));
        let f64v = &d.vars[d.var("all_Float64").unwrap()];
        assert_eq!(f64v.start, vec![0.5, 0.25]);
        assert_eq!(f64v.dims, vec![Dim::Fixed(2)]);
        // The variables the adapter uses are unchanged by the additions.
        assert_eq!(d.states.len(), 1);
        assert_eq!(d.vars[d.states[0]].name, "x");
        assert_eq!(d.vars.len(), 9 + 15);
    }

    #[test]
    fn fmi2_every_optional_attribute_of_every_variable_type_is_accepted() {
        let xml = with_every_attribute(
            include_str!("../../../tests/fmu/di2/modelDescription.xml"),
            "description=\"Double",
            include_str!("../../../tests/fmu/attrs/fmi2_types.xml"),
            include_str!("../../../tests/fmu/attrs/fmi2_variables.xml"),
        );
        let d = Description::parse(&xml).unwrap_or_else(|e| panic!("{e}"));
        let v = &d.vars[d.var("all_Real").unwrap()];
        assert_eq!((v.ty.clone(), v.start.clone()), (Type::Real, vec![0.5]));
        assert_eq!(
            d.vars[d.var("all_Enumeration").unwrap()].ty,
            Type::Other("Enumeration")
        );
        let names: Vec<&str> = d.states.iter().map(|&i| d.vars[i].name.as_str()).collect();
        assert_eq!(names, ["pos", "vel"]);
    }

    #[test]
    fn an_attribute_outside_the_schema_is_still_refused() {
        let xml = include_str!("../../../tests/fmu/lin3/modelDescription.xml").replacen(
            "<Float64 name=\"u\"",
            "<Float64 colour=\"red\" name=\"u\"",
            1,
        );
        let e = Description::parse(&xml).unwrap_err();
        assert_eq!(
            e,
            "modelDescription.xml: unknown field \"colour\" in element \"FmiFloat64\""
        );
    }
}
