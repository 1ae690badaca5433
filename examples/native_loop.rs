//! The native Rust baseline of `tools/bench/vecenv_vs_native.py`: N environments stepped in turn
//! with do-nothing, one thread, as the Python `VecEnv` steps them (env i on chronic i mod the
//! number of chronics, where `VecEnv.reset(seed=...)` puts it). With N = 1 it is the
//! `gridsentry episode` loop; with N = the VecEnv's size it pays the same cache misses of N
//! environment states, so the ratio measures the bindings alone.
//!
//!     cargo run --release --example native_loop -- DATASET ENVS STEPS [RUNS]
//!
//! Prints `native_loop: ENVS envs x STEPS steps: RATE env-steps/s` (the fastest of RUNS loops,
//! each after a reset of every env that is not timed).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use gridsentry::env::action::Action;
use gridsentry::env::environment::Env;
use gridsentry::grid::grid2op;

fn arg<T: std::str::FromStr>(args: &[String], i: usize, name: &str) -> anyhow::Result<T>
where
    T::Err: std::fmt::Display,
{
    let s = args
        .get(i)
        .with_context(|| format!("missing {name} (usage: DATASET ENVS STEPS [RUNS])"))?;
    s.parse().map_err(|e| anyhow::anyhow!("{name} {s:?}: {e}"))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dataset: PathBuf = arg(&args, 0, "DATASET")?;
    let envs: usize = arg(&args, 1, "ENVS")?;
    let steps: usize = arg(&args, 2, "STEPS")?;
    let runs: usize = if args.len() > 3 {
        arg(&args, 3, "RUNS")?
    } else {
        5
    };
    if envs == 0 || steps == 0 || runs == 0 {
        bail!("ENVS, STEPS and RUNS must be at least 1");
    }
    let ds = grid2op::load(&dataset)?;
    let n_chronics = ds.chronics.len();
    if n_chronics == 0 {
        bail!("{}: the dataset has no chronics", dataset.display());
    }
    let mut pool = Vec::with_capacity(envs);
    for _ in 0..envs {
        pool.push(Env::new(ds.clone())?);
    }
    let nothing = Action::do_nothing(&pool[0].layout);
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        for (i, env) in pool.iter_mut().enumerate() {
            env.reset(i % n_chronics, 0, None, 0)?;
        }
        let started = Instant::now();
        for _ in 0..steps {
            for (i, env) in pool.iter_mut().enumerate() {
                let r = env.step(&nothing)?;
                if r.done {
                    bail!("env {i} ended inside the timed loop: lower STEPS");
                }
                env.recycle(r);
            }
        }
        best = best.min(started.elapsed().as_secs_f64());
    }
    println!(
        "native_loop: {envs} envs x {steps} steps: {:.0} env-steps/s",
        (envs * steps) as f64 / best
    );
    Ok(())
}
