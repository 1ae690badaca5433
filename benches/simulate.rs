//! Criterion benchmark of `Env::simulate`, the daemon's candidate check: one step predicted from
//! the current state without advancing, for do-nothing and for the topology candidates of the
//! action table (rte_case14_realistic, 50 steps into chronic 0). `cycle9` simulates nine
//! different actions in turn, as the guard does for its top-8 candidates plus do-nothing.

use std::path::Path;

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use gridsentry::env::Env;
use gridsentry::env::action_table::{ActionTable, TableAction, TableOptions};
use gridsentry::grid::grid2op;

fn env_after(steps: usize) -> Env {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/rte_case14_realistic");
    let mut env = Env::new(grid2op::load(&dir).expect("dataset")).expect("env");
    env.reset(0, 0, None, 0).expect("reset");
    let nothing = gridsentry::env::action::Action::do_nothing(&env.layout);
    for _ in 0..steps {
        env.step(&nothing).expect("step");
    }
    env
}

fn bench(c: &mut Criterion) {
    let mut env = env_after(50);
    let table = ActionTable::build(&env.base, &env.layout, &env.gens, &TableOptions::default());
    let nothing = gridsentry::env::action::Action::do_nothing(&env.layout);
    let topo: Vec<_> = table
        .actions
        .iter()
        .filter(|a| matches!(a, TableAction::SetSubstation { .. }))
        .take(8)
        .map(|a| a.to_action(&env.layout))
        .collect();
    let mut nine = vec![nothing.clone()];
    nine.extend(topo.iter().cloned());

    c.bench_function("simulate/do-nothing", |b| {
        b.iter(|| black_box(env.simulate(&nothing).expect("simulate")))
    });
    c.bench_function("simulate/topology", |b| {
        b.iter(|| black_box(env.simulate(&topo[0]).expect("simulate")))
    });
    c.bench_function("simulate/cycle9", |b| {
        b.iter(|| {
            for a in &nine {
                black_box(env.simulate(a).expect("simulate"));
            }
        })
    });
    c.bench_function("step/clone+do-nothing", |b| {
        b.iter(|| {
            let mut e = env.clone();
            black_box(e.step(&nothing).expect("step"))
        })
    });
    c.bench_function("env/clone", |b| b.iter(|| black_box(env.clone())));
}

criterion_group!(benches, bench);
criterion_main!(benches);
