//! `psac`: parse the command line, run the command, map errors to exit codes.

use clap::Parser;

// The commands' bodies and the command line, private to the binary (the library is the
// engine; its API is `psac`'s). Their fields are documented by their `--help` text.
#[allow(missing_docs)]
mod app;

#[global_allocator]
static ALLOCATOR: psac::Allocator = mimalloc::MiMalloc;

/// Mesa's drivers print "XDG_RUNTIME_DIR is invalid or not set" twice per adapter probe when
/// the variable is missing (containers, cron, CI): give them a private directory first. Runs
/// before any thread exists.
#[cfg(unix)]
fn private_runtime_dir() {
    use std::os::unix::fs::PermissionsExt;
    let valid = std::env::var_os("XDG_RUNTIME_DIR")
        .map(std::path::PathBuf::from)
        .is_some_and(|d| d.is_dir());
    if valid {
        return;
    }
    let uid =
        std::fs::metadata("/proc/self").map_or(0, |m| std::os::unix::fs::MetadataExt::uid(&m));
    let dir = std::env::temp_dir().join(format!("psac-runtime-{uid}"));
    if std::fs::create_dir_all(&dir).is_ok()
        && std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).is_ok()
    {
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

#[cfg(not(unix))]
fn private_runtime_dir() {}

fn main() {
    private_runtime_dir();
    // A closed stdout (`psac model fk < in | head -1`) ends psac quietly, as it ends any Unix
    // tool, instead of a panic on the failed write (Rust ignores SIGPIPE by default).
    // A parent that blocks SIGINT or SIGTERM (Ray's worker threads do) passes the mask on:
    // unblock them, so that a stop asked for is a stop honoured (checkpoint, exit 130).
    #[cfg(unix)]
    // SAFETY: restoring a signal's default disposition and this thread's mask before any
    // other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
    }
    // RUST_LOG (e.g. RUST_LOG=info or psac=debug) chooses the log lines; by default warnings
    // and the per-epoch progress lines of a batch job (target psac::progress).
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,psac::progress=info")),
        )
        .with_writer(std::io::stderr)
        // Colour codes only on a terminal: a batch job's log stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    let cli = app::cli::Cli::parse();
    if let Err(e) = app::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
