//! The robot's MAVLink runtime: the vehicle core (sans-I/O), the virtual board, framing and
//! signing, and the thin tokio driver that moves bytes between them, the serial board and the
//! ground link.
#![deny(missing_docs)]

#[macro_use]
pub mod console;

pub mod args;
pub mod board;
pub mod codec;
pub mod conn;
pub mod files;
pub mod frames;
pub mod gcs;
pub mod loopback;
pub mod mavparams;
pub mod params;
pub mod pty;
pub mod runtime;
pub mod signals;
pub mod simloop;
pub mod streams;
pub mod vehicle;
