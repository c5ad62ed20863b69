//! The `exemplar` command line: a thin layer over the library crate.

use std::process::ExitCode;

fn main() -> ExitCode {
    exemplar::cli::main()
}
