//! Command-line interface: argument parsing (clap) and the subcommands. Each subcommand lives in
//! its own file and returns an exit code; errors are printed with their full cause chain.

mod actions;
mod episode;
mod pf;
mod scenarios;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "gridsentry",
    version,
    about = "Real-time dispatch assistant for power-grid operators"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve one power flow on a grid2op dataset folder or a MATPOWER .m case and print it.
    Pf(pf::PfArgs),
    /// Run one episode of the L2RPN environment (a simple agent or a scripted action log).
    Episode(episode::EpisodeArgs),
    /// Build the agents' discrete action table for a dataset.
    Actions(actions::ActionsArgs),
    /// List a dataset's episodes and their train / validation / test split.
    Scenarios(scenarios::ScenariosArgs),
}

/// Write to stdout; a closed pipe (`gridsentry pf … | head`) ends the output quietly.
pub(crate) fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Pf(args) => pf::run(&args),
        Command::Episode(args) => episode::run(&args),
        Command::Scenarios(args) => scenarios::run(&args),
        Command::Actions(args) => actions::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
