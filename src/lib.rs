//! `usm`: time-domain simulator of travelling-wave ultrasonic motors.
//!
//! One pipeline, one direction: scenario -> model (immutable) -> state ->
//! integrator -> recorder -> files. Each stage lives in its own module.
pub mod analysis;
pub mod cli;
pub mod contact;
pub mod friction;
pub mod integrate;
pub mod model;
pub mod record;
pub mod scenario;
pub mod sim;
pub mod steady;
pub mod study;
