//! Command-line interface: argument parsing (clap) and the subcommands. Each subcommand lives in
//! its own file and returns an exit code; errors are printed with their full cause chain.

mod actions;
mod console;
mod demo;
mod doctor;
mod episode;
mod eval;
mod eval_trace;
pub mod inspect;
mod node;
mod pf;
mod recover;
mod replay;
mod run;
mod scenarios;
mod sim;
mod survey;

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
    /// The closed-loop demo: simulator + daemon in one process over iceoryx2 (or ROS 2).
    #[command(mut_arg("ros2", |a| a.help(
        "Also publish both nodes' messages on ROS 2 (iceoryx2 keeps carrying the closed loop); \
         with --no-iceoryx2 the loop itself runs over ROS 2 (DDS on loopback unless the config \
         says otherwise; ROS_DOMAIN_ID honoured; default: the config's transport.ros2)"
    )))]
    Demo(demo::DemoArgs),
    /// The daemon: telemetry in, recommendations out.
    #[command(mut_arg("ros2", |a| a.help(
        "Also take telemetry and publish recommendations and status on ROS 2 (DDS on loopback \
         unless the config says otherwise; ROS_DOMAIN_ID honoured; default: the config's \
         transport.ros2)"
    )))]
    Run(run::RunArgs),
    /// The scenario replayer: telemetry and events out; with --closed-loop (or the config's
    /// sim.closed_loop) the recommendations received are applied.
    #[command(mut_arg("ros2", |a| a.help(
        "Also publish telemetry and events and take recommendations on ROS 2 (DDS on loopback \
         unless the config says otherwise; ROS_DOMAIN_ID honoured; default: the config's \
         transport.ros2)"
    )))]
    Sim(sim::SimCmdArgs),
    /// Evaluate an agent on held-out episodes (the paper's tables).
    Eval(eval::EvalArgs),
    /// Which lines a one-line attack turns into an immediate blackout (the attackable subset).
    AttackSurvey(survey::SurveyArgs),
    /// Re-publish an MCAP log, or re-run a model over its telemetry and compare.
    #[command(mut_arg("ros2", |a| a.help(
        "Also re-publish on ROS 2 (DDS on loopback unless the config says otherwise; \
         ROS_DOMAIN_ID honoured; default: the config's transport.ros2); with iceoryx2 on too, \
         each message is published once per transport"
    )))]
    Replay(replay::ReplayArgs),
    /// What an MCAP log holds.
    Inspect(inspect::InspectArgs),
    /// The operator console over a recorded MCAP log, in a browser.
    Console(console::ConsoleArgs),
    /// Finish unfinished MCAP logs (a recorder killed before closing its file), in a record
    /// directory or one file, so that every MCAP reader takes them.
    Recover(recover::RecoverArgs),
    /// What this installation will use, and whether it works.
    Doctor(doctor::DoctorArgs),
}

/// Standard output that notes when its reader went away (`gridsentry … | head`): the write
/// that meets the closed pipe still fails (so a streaming command stops), and
/// [`Stdout::closed`] tells the command to end quietly with success.
pub(crate) struct Stdout {
    inner: std::io::StdoutLock<'static>,
    closed: bool,
}

impl Stdout {
    pub(crate) fn lock() -> Stdout {
        Stdout {
            inner: std::io::stdout().lock(),
            closed: false,
        }
    }
    /// Whether a write met a closed pipe.
    pub(crate) fn closed(&self) -> bool {
        self.closed
    }
    fn note<T>(&mut self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r
            && e.kind() == std::io::ErrorKind::BrokenPipe
        {
            self.closed = true;
        }
        r
    }
}

impl std::io::Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = self.inner.write(buf);
        self.note(r)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let r = self.inner.flush();
        self.note(r)
    }
}

/// Write to stdout; a closed pipe (`gridsentry pf … | head`) ends the output quietly.
pub(crate) fn emit(text: &str) {
    use std::io::Write;
    let mut out = Stdout::lock();
    let _ = out.write_all(text.as_bytes()).and_then(|_| out.flush());
}

/// The whole command line (every subcommand and flag), for tests that walk its help.
pub fn command() -> clap::Command {
    <Cli as clap::CommandFactory>::command()
}

/// A progress bar (`what`, count, ETA) on stderr, drawn only when stderr is a terminal
/// (indicatif's own check) and not `quiet`; `len` None: a spinner with the elapsed time.
pub(crate) fn progress_bar(len: Option<u64>, what: &str, quiet: bool) -> indicatif::ProgressBar {
    let target = if quiet {
        indicatif::ProgressDrawTarget::hidden()
    } else {
        indicatif::ProgressDrawTarget::stderr()
    };
    let bar = indicatif::ProgressBar::with_draw_target(len, target);
    let template = if len.is_some() {
        "{prefix} [{bar:30}] {pos}/{len} {msg} (elapsed {elapsed}, ETA {eta})"
    } else {
        "{prefix} {spinner} {msg} (elapsed {elapsed})"
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_string());
    if len.is_none() && !quiet {
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
    }
    bar
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(crate::logging::env_filter())
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Pf(args) => pf::run(&args),
        Command::Episode(args) => episode::run(&args),
        Command::Scenarios(args) => scenarios::run(&args),
        Command::Actions(args) => actions::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::AttackSurvey(args) => survey::run(&args),
        Command::Inspect(args) => inspect::run(&args),
        Command::Console(args) => console::run(&args),
        Command::Recover(args) => recover::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Doctor(args) => doctor::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
