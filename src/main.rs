//! Entry point: parses the command line and runs a subcommand, or opens the app when there is none.

fn main() -> std::process::ExitCode {
    handmocap::cli::main()
}
