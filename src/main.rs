//! `psac`: parse the command line, run the command, map errors to exit codes.

use clap::Parser;

fn main() {
    let cli = psac::cli::Cli::parse();
    if let Err(e) = psac::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
