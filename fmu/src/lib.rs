//! agvnav's navigator and plant as FMI 2.0 Co-Simulation FMUs: the interfaces declared once,
//! the model description generated from them, a safe instance with the FMI state machine, and
//! the C entry points (the only `unsafe` code of the project).

#![deny(missing_docs)]

pub mod ffi;
pub mod instance;
pub mod runtime;
pub mod spec;
pub mod table;
pub mod uri;
pub mod xml;
