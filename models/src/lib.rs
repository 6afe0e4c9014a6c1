//! agvnav core: the navigation method of the paper and the AGV plant model, as plain Rust over plain data.
//!
//! Nothing in this crate does I/O, reads a clock, or knows of MAVLink, FMI or tokio: time comes in
//! as `dt`, randomness as a seed, files as text or bytes that the caller has read.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod config;
pub mod costmap;
pub mod dijkstra;
pub mod fmath;
pub mod fuzzy;
pub mod geom;
pub mod grid;
pub mod heading;
pub mod mapfile;
pub mod navigator;
pub mod occupancy;
pub mod odometry;
pub mod plant;
pub mod rng;
pub mod sim;
pub mod text;
pub mod vff;
pub mod window;
pub mod worldfile;
