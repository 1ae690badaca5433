//! `gridsentry actions`: build the agents' discrete action table for a dataset (unitary topologies
//! filtered by simulation on sample states, reconnections, redispatch steps) and write it as JSON
//! with its hash.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::env::Env;
use crate::env::action_table::{ActionTable, TableAction, TableOptions};
use crate::env::split;
use crate::grid::grid2op;

#[derive(clap::Args)]
pub struct ActionsArgs {
    /// grid2op dataset folder.
    #[arg(long, default_value = "data/l2rpn_case14_sandbox")]
    dataset: PathBuf,
    /// Keep topologies that leave a line end alone on a busbar (grid2op's default enumeration).
    #[arg(long)]
    add_alone_line: bool,
    /// Redispatch steps in MW (each up and down), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "5,10")]
    redispatch: Vec<f64>,
    /// Sample states for the game-over filter: the first row of this many train episodes'
    /// chronics (0 = no filter).
    #[arg(long, default_value_t = 3)]
    samples: usize,
    /// Where to write the table (JSON); printed to stdout when absent.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: &ActionsArgs) -> anyhow::Result<ExitCode> {
    let ds = grid2op::load(&args.dataset)?;
    let opts = TableOptions {
        add_alone_line: args.add_alone_line,
        redispatch_steps: args.redispatch.clone(),
        ..Default::default()
    };
    let n_chronics = ds.chronics.len();
    let length = 1;
    let episodes = if args.samples == 0 {
        Vec::new()
    } else {
        split::episodes(&ds.chronics, length, split::BadChronics::Fail)
            .with_context(|| format!("{}: sampling states", args.dataset.display()))?
            .episodes
    };
    let samples: Vec<(usize, usize)> = episodes
        .into_iter()
        .filter(|e| e.split == split::Split::Train)
        .map(|e| (e.chronic, e.start))
        .step_by(97)
        .take(args.samples)
        .collect();
    let mut env = Env::new(ds)?;
    let mut table = ActionTable::build(
        &env.base.clone(),
        &env.layout.clone(),
        &env.gens.clone(),
        &opts,
    );
    let removed = table.drop_game_overs(&mut env, &samples)?;
    let topologies = table
        .actions
        .iter()
        .filter(|a| matches!(a, TableAction::SetSubstation { .. }))
        .count();
    let json = table.to_json();
    match &args.out {
        Some(path) => {
            std::fs::write(path, &json).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            super::emit(&format!(
                "{} actions ({topologies} topologies after dropping {removed} game overs on {} sample states of {n_chronics} chronics), hash {} → {}\n",
                table.len(),
                samples.len(),
                table.hash(),
                path.display()
            ));
        }
        None => super::emit(&format!("{json}\n")),
    }
    Ok(ExitCode::SUCCESS)
}
