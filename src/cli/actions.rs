//! `gridsentry actions`: build the agents' discrete action table for a dataset (unitary topologies
//! filtered by simulation on sample states, reconnections, redispatch steps) and write it as JSON
//! with its hash.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::env::Env;
use crate::env::action_table::{ActionTable, TableAction, TableOptions};
use crate::env::split;
use crate::env::table_selection::{self, SelectOptions};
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
    /// Choose a reduced table of this many topology and redispatch entries by simulation on
    /// states of the train split under the dataset's own opponent (`env::table_selection`)
    /// instead of writing the full enumeration.
    #[arg(long)]
    select: Option<usize>,
    /// Write the table the agents use on this dataset (`eval`, `run`, `sim`, the bindings'
    /// default) instead of building one: its stored reduced table (`data/tables`, the 36- and
    /// 118-bus grids), else the default enumeration without the game-over filter.
    #[arg(long, conflicts_with = "select")]
    in_use: bool,
    /// Write the planner's wider table (`agent.planner.wide_table`,
    /// `data/tables/<grid>.planner.json`): the agents' table (--in-use) followed by the entries
    /// of the enumeration built by the options above that it lacks, so that every entry of the
    /// agents' table (a model's action space) keeps its index.
    #[arg(long, conflicts_with_all = ["select", "in_use"])]
    planner: bool,
    /// With --select: how the states are sampled and the candidates screened.
    #[command(flatten)]
    selection: SelectionArgs,
}

#[derive(clap::Args)]
struct SelectionArgs {
    /// Sampled states (max rho ≥ --rho-min) the pool is simulated on.
    #[arg(long, default_value_t = 120)]
    states: usize,
    /// States on which substations with more than --screen-above configurations are searched in full.
    #[arg(long, default_value_t = 4)]
    screen_states: usize,
    /// Substations with more configurations than this are screened (searched in full on
    /// --screen-states states only) instead of entering the pool whole.
    #[arg(long, default_value_t = 1000)]
    screen_above: usize,
    /// Best configurations of such a substation kept per screened state.
    #[arg(long, default_value_t = 150)]
    screen_keep: usize,
    /// Only states whose max rho is at least this are sampled (the states where an action matters).
    #[arg(long, default_value_t = 0.9)]
    rho_min: f64,
    /// A state is covered by an entry whose simulated max rho is within this of the state's best.
    #[arg(long, default_value_t = 0.02)]
    within: f64,
    /// Steps per sampling run.
    #[arg(long, default_value_t = 288)]
    horizon: usize,
    /// Steps between the starts of two sampling runs in an episode.
    #[arg(long, default_value_t = 96)]
    start_every: usize,
    /// Seeds the opponent of the sampling runs (run k: seed · 1000003 + k) and the reservoir.
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Threads simulating the pool.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Episode length of the split the states come from (its train part).
    #[arg(long, default_value_t = 864)]
    length: usize,
    /// The adversary of the sampling runs: the dataset's own opponent, or none (for a dataset
    /// whose opponent gridsentry does not implement, e.g. l2rpn_idf_2023's).
    #[arg(long, default_value = "dataset", value_parser = ["dataset", "none"])]
    adversary: String,
}

pub fn run(args: &ActionsArgs) -> anyhow::Result<ExitCode> {
    if let Some(size) = args.select {
        return select(args, size);
    }
    if args.in_use {
        return in_use(args);
    }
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
    if args.planner {
        let agents = crate::node::setup::action_table(&env)?;
        let wide = agents.extended_with(&table);
        return write_table(
            &wide,
            args.out.as_ref(),
            &format!(
                "{} actions (the agents' {} and {} more of the enumeration)",
                wide.len(),
                agents.len(),
                wide.len() - agents.len()
            ),
        );
    }
    let topologies = table
        .actions
        .iter()
        .filter(|a| matches!(a, TableAction::SetSubstation { .. }))
        .count();
    write_table(
        &table,
        args.out.as_ref(),
        &format!(
            "{} actions ({topologies} topologies after dropping {removed} game overs on {} sample states of {n_chronics} chronics)",
            table.len(),
            samples.len(),
        ),
    )
}

/// Write `table` to `out` and say what it is (`what`) with its hash, or print it.
fn write_table(table: &ActionTable, out: Option<&PathBuf>, what: &str) -> anyhow::Result<ExitCode> {
    let json = table.to_json();
    match out {
        Some(path) => {
            std::fs::write(path, &json).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            super::emit(&format!(
                "{what}, hash {} → {}\n",
                table.hash(),
                path.display()
            ));
        }
        None => super::emit(&format!("{json}\n")),
    }
    Ok(ExitCode::SUCCESS)
}

/// `--in-use`: the agents' table (`node::setup::action_table`), as built or stored.
fn in_use(args: &ActionsArgs) -> anyhow::Result<ExitCode> {
    let (env, _grid) = crate::node::setup::load_env(&args.dataset)?;
    let table = crate::node::setup::action_table(&env)?;
    let source =
        if crate::env::stored_tables::stored(&env.base.name, &env.layout, &env.gens, &env.storage)
            .is_some()
        {
            "the stored table"
        } else {
            "the default enumeration"
        };
    write_table(
        &table,
        args.out.as_ref(),
        &format!("{} actions ({source} the agents use)", table.len()),
    )
}

/// `--select`: the reduced table (`env::table_selection`), with its report on stderr.
fn select(args: &ActionsArgs, size: usize) -> anyhow::Result<ExitCode> {
    let a = &args.selection;
    let opts = SelectOptions {
        size,
        states: a.states,
        screen_states: a.screen_states,
        screen_above: a.screen_above,
        screen_keep: a.screen_keep,
        rho_min: a.rho_min,
        within: a.within,
        horizon: a.horizon,
        start_every: a.start_every,
        seed: a.seed,
        threads: a.threads.max(1),
    };
    let (mut env, grid) = crate::node::setup::load_env(&args.dataset)?;
    let episodes = crate::node::setup::split_episodes(&env, "train", a.length)?;
    let spec = crate::node::setup::AdversarySpec {
        kind: &a.adversary,
        schedule: "paper",
        attack_duration: None,
        lines: None,
        seed: a.seed,
        dataset: &args.dataset,
    };
    crate::node::setup::adversary(&mut env, &grid, &spec, None)?;
    let runs = table_selection::runs_of(&episodes, &opts);
    let (table, report) = table_selection::select(&mut env, &runs, &opts)
        .with_context(|| format!("{}: selecting the action table", args.dataset.display()))?;
    eprintln!("{}", serde_json::to_string(&report)?);
    write_table(
        &table,
        args.out.as_ref(),
        &format!(
            "{} actions selected from a pool of {} on {} states",
            table.len(),
            report.pool,
            report.states
        ),
    )
}
