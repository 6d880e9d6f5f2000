//! The `dmpc-cli` binary: parses arguments and hands them to [`dmpc_cli::run`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    init_logging();
    let cli = match dmpc_cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() => {
            // A usage error echoes the value given: shortened like every other message.
            eprint!("{}", dmpc_cli::message::shorten(&e.render().to_string()));
            return ExitCode::from(2);
        }
        Err(e) => e.exit(),
    };
    match dmpc_cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", dmpc_cli::message::shorten(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}

/// Warnings (dropped messages, faults, aborts) go to stderr as they happen; `RUST_LOG`
/// chooses others (e.g. `RUST_LOG=dmpc=debug`). zenoh's own warnings are kept back to
/// errors unless `RUST_LOG` asks for them.
fn init_logging() {
    use std::io::IsTerminal;
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn,zenoh=error"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}
