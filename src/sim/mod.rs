//! The transient simulator: the motor as an ODE system (state, right-hand
//! side, energies), its drive (voltages, schedules, loads), the material-point
//! contact layer, and the run loop that writes MCAP.

pub mod drive;
pub mod layer;
pub(crate) mod output;
pub mod profile;
pub mod run;
pub mod system;
pub mod topology;

pub use output::topic_fields;
pub use run::{integrator_settings, run, RunOptions, RunSummary};
pub use system::{Load, MotorSystem};
