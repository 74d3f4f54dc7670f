//! FMUs (FMI 2.0 and 3.0, model exchange and co-simulation) as EMBOCON plugins:
//! `libembocon_fmu.so`.
//!
//! One library exports both the **Model** interface (`createModel` ..., configured by
//! `EMBOCON_FMU_MODEL`) and the **SimulationApplication** interface (`createSimApp` ...,
//! configured by `EMBOCON_FMU_SIM`); their symbol names do not overlap, so one FMU can be
//! the model, the plant, or both. Each variable names an `.fmu` file or a TOML settings
//! file (see the README's "Using FMUs" for the keys and the support table).
//!
//! At create time the FMU is unpacked into a private temporary folder (removed at free, or
//! at exit for an instance never freed),
//! `modelDescription.xml` is read with `fmi-schema`, the binary for this platform is
//! loaded `RTLD_NOW | RTLD_LOCAL`, every function the role needs is resolved, the start
//! values are set (FMI 3 structural parameters in configuration mode) and the instance is
//! initialized. Whatever fails is one line on stderr naming the FMU and the reason; the
//! create function then returns NULL and every count is 0, so the executive's setup stops.
//!
//! The FMU's log messages go to stderr at create and free; during steps they are only
//! counted (the logger is a small C shim, since FMI 2's logger is C-variadic).
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod api;
pub mod call;
pub mod describe;
pub mod fmi2;
pub mod fmi3;
pub mod fmu;
pub mod log;
pub mod model;
pub mod plant;
pub mod schema;
pub mod settings;
pub mod timing;
pub mod unpacked;

pub use model::FmuModel;
pub use plant::FmuPlant;

embocon_sdk::export_model!(model::FmuModel);
embocon_sdk::export_simulation!(plant::FmuPlant);
