//! Lines to standard output and standard error that never panic, for `robot` and `ground`:
//! `println!` and `eprintln!` panic when the write fails (a closed pipe, `ground watch | head`;
//! a terminal gone, a robot started from a session that then closed).
//!
//! - [`outln!`](crate::outln): the program's output. A reader that went away ends the program
//!   quietly with status 141, as a shell reports SIGPIPE: nobody reads the rest.
//! - [`errln!`](crate::errln): a diagnostic. One that cannot be written is dropped and the
//!   program goes on: a robot on its way must not stop because its log went nowhere.

use std::io::Write;

/// The status of a program whose standard output closed (128 + SIGPIPE, as a shell says).
pub const CLOSED_OUTPUT_STATUS: i32 = 141;

/// Prints a line to standard output, like `println!`, but a failed write ends the program
/// with status [`CLOSED_OUTPUT_STATUS`](crate::console::CLOSED_OUTPUT_STATUS) instead of a
/// panic.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::console::out_line(format_args!($($arg)*))
    };
}

/// Prints a line to standard error, like `eprintln!`, but a failed write is dropped instead
/// of a panic.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::console::err_line(format_args!($($arg)*))
    };
}

/// The function behind [`outln!`](crate::outln).
pub fn out_line(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    let written = out
        .write_fmt(args)
        .and_then(|_| out.write_all(b"\n"))
        .and_then(|_| out.flush());
    if written.is_err() {
        std::process::exit(CLOSED_OUTPUT_STATUS);
    }
}

/// The function behind [`errln!`](crate::errln).
pub fn err_line(args: std::fmt::Arguments<'_>) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_fmt(args).and_then(|_| err.write_all(b"\n"));
}
