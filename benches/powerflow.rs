//! Criterion benchmarks of the power flow: AC from a flat start, AC warm start after a +1 %
//! injection change, DC, for the sandbox grid and MATPOWER case118/case300, plus the dense-versus-
//! sparse choice on the 14-bus Jacobian (the evidence behind `linsolve::DENSE_MAX`). Absolute
//! speeds against lightsim2grid come from `tools/bench/pf_vs_lightsim2grid.py`, which times both
//! engines in one run.

use std::path::Path;

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use gridsentry::grid::{Network, grid2op, matpower};
use gridsentry::powerflow::{AcOptions, Init, PowerFlow};

fn sandbox() -> Network {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox");
    let ds = grid2op::load(&dir).expect("sandbox dataset");
    let mut net = ds.network;
    grid2op::Injections::read(&ds.chronics[0], &net, 0)
        .expect("chronic row 0")
        .apply(&mut net);
    net
}

fn case(name: &str) -> Network {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/matpower/{name}.m"));
    matpower::load(&path).expect("MATPOWER case")
}

fn scaled(net: &Network, factor: f64) -> Network {
    let mut out = net.clone();
    for l in &mut out.loads {
        l.p_mw *= factor;
        l.q_mvar *= factor;
    }
    for g in &mut out.gens {
        g.p_mw *= factor;
    }
    out
}

fn bench_case(c: &mut Criterion, label: &str, net: &Network) {
    let topo = net.initial_topology.clone();
    let flat = AcOptions {
        init: Init::Flat,
        ..Default::default()
    };
    let warm = AcOptions {
        init: Init::Warm,
        ..Default::default()
    };
    let up = scaled(net, 1.01);
    let mut pf = PowerFlow::new();
    c.bench_function(&format!("{label}/ac_flat"), |b| {
        b.iter(|| black_box(pf.solve_ac(net, &topo, &flat).expect("solvable")))
    });
    let mut k = 0usize;
    c.bench_function(&format!("{label}/ac_warm_1pct"), |b| {
        b.iter(|| {
            k += 1;
            let case = if k.is_multiple_of(2) { &up } else { net };
            black_box(pf.solve_ac(case, &topo, &warm).expect("solvable"))
        })
    });
    c.bench_function(&format!("{label}/dc"), |b| {
        b.iter(|| {
            k += 1;
            let case = if k.is_multiple_of(2) { &up } else { net };
            black_box(pf.solve_dc(case, &topo).expect("solvable"))
        })
    });
}

fn powerflow(c: &mut Criterion) {
    let sb = sandbox();
    bench_case(c, "sandbox14", &sb);
    bench_case(c, "case118", &case("case118"));
    bench_case(c, "case300", &case("case300"));

    let topo = sb.initial_topology.clone();
    for (label, dense_max) in [("dense", 100), ("sparse", 0)] {
        let opts = AcOptions {
            init: Init::Flat,
            dense_max,
            ..Default::default()
        };
        let mut pf = PowerFlow::new();
        c.bench_function(&format!("sandbox14/ac_flat_{label}_jacobian"), |b| {
            b.iter(|| black_box(pf.solve_ac(&sb, &topo, &opts).expect("solvable")))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = powerflow
}
criterion_main!(benches);
