//! The `tomomesh` command line: parses, calls the library, maps errors to exit codes.

mod cli;

fn main() {
    std::process::exit(cli::run());
}
