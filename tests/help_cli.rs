//! Every argument of every subcommand has a description in `--help` (clap's command tree, walked
//! through the library), and the texts that differ per subcommand (`--ros2`) say what that
//! subcommand does with it.

use clap::Command;

/// (command path, argument id) of every argument without a help text, subcommands included.
fn undocumented(cmd: &Command, path: &str, out: &mut Vec<String>) {
    for arg in cmd.get_arguments() {
        let id = arg.get_id().as_str();
        if id == "help" || id == "version" {
            continue;
        }
        let text = arg
            .get_help()
            .or(arg.get_long_help())
            .map(|h| h.to_string())
            .unwrap_or_default();
        if text.trim().is_empty() {
            out.push(format!("{path} {id}"));
        }
    }
    for sub in cmd.get_subcommands() {
        if sub.get_about().is_none() {
            out.push(format!("{path} {} (no description)", sub.get_name()));
        }
        undocumented(sub, &format!("{path} {}", sub.get_name()), out);
    }
}

#[test]
fn every_flag_of_every_subcommand_has_a_description() {
    let mut cmd = gridsentry::cli::command();
    cmd.build();
    let mut missing = Vec::new();
    undocumented(&cmd, "gridsentry", &mut missing);
    assert!(
        cmd.get_subcommands().count() >= 13,
        "the walk found the subcommands"
    );
    assert!(
        missing.is_empty(),
        "arguments without a description in --help:\n{}",
        missing.join("\n")
    );
}

#[test]
fn ros2_help_says_what_each_subcommand_does_with_it() {
    let cmd = gridsentry::cli::command();
    let help = |sub: &str| {
        let s = cmd.find_subcommand(sub).expect("subcommand");
        let a = s
            .get_arguments()
            .find(|a| a.get_id() == "ros2")
            .expect("--ros2");
        a.get_help().expect("help").to_string()
    };
    assert!(help("demo").contains("both nodes"), "{}", help("demo"));
    assert!(help("run").contains("take telemetry"), "{}", help("run"));
    assert!(help("sim").contains("publish telemetry"), "{}", help("sim"));
    assert!(help("replay").contains("re-publish"), "{}", help("replay"));
    for sub in ["run", "sim", "replay"] {
        assert!(!help(sub).contains("demo"), "{sub}: {}", help(sub));
    }
}
