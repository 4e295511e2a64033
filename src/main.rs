//! `psac`: parse the command line, run the command, map errors to exit codes.

use clap::Parser;

fn main() {
    // RUST_LOG (e.g. RUST_LOG=info or psac=debug) turns on the log lines; warnings by default.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let cli = psac::cli::Cli::parse();
    if let Err(e) = psac::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
