//! The `gridsentry` binary: parses the command line and hands over to [`gridsentry::cli`].

fn main() -> std::process::ExitCode {
    gridsentry::cli::main()
}
