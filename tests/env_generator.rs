//! The scenario generator: deterministic for a seed, the grid2op chronics format (read back by the
//! same loader grid2op's datasets use), injections within the documented variation, and playable.

use std::path::PathBuf;

use gridsentry::env::generator::{GeneratorOptions, generate};
use gridsentry::env::scenario::Scenario;
use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gridsentry-gen-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn generated_scenarios_are_deterministic_and_playable() {
    let src =
        grid2op::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox"))
            .expect("sandbox");
    let opts = GeneratorOptions {
        count: 3,
        length: 864,
        seed: 7,
        ..Default::default()
    };
    let (a, b) = (tmp("a"), tmp("b"));
    let fa = generate(&src, &a, &opts).expect("generate a");
    let fb = generate(&src, &b, &opts).expect("generate b");
    for (x, y) in fa.iter().zip(&fb) {
        for file in ["load_p.csv", "prod_p.csv", "load_q_forecasted.csv"] {
            assert_eq!(
                std::fs::read(x.join(file)).expect("a"),
                std::fs::read(y.join(file)).expect("b"),
                "{file}"
            );
        }
    }
    let ds = grid2op::load(&a).expect("generated folder is a grid2op dataset");
    assert_eq!(ds.chronics.len(), 3);
    let base_load: f64 = Scenario::load(&src.chronics[0], &src.network)
        .expect("src")
        .load_p[0]
        .iter()
        .sum();
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network).expect("read back");
        assert_eq!(sc.rows(), 865);
        assert!(sc.forecast.is_some());
        let total: f64 = sc.load_p[0].iter().sum();
        assert!(
            (total / base_load - 1.0).abs() < 0.5,
            "load stays in a plausible range: {total} vs {base_load}"
        );
        for row in &sc.prod_p {
            for (g, c) in ds.gen_characteristics.iter().enumerate() {
                assert!(
                    row[g] >= c.pmin_mw - 1e-3 && row[g] <= c.pmax_mw + 1e-3,
                    "gen {g} within its limits"
                );
            }
        }
    }
    let mut env = Env::new(ds).expect("env");
    let mut longest = 0;
    for c in 0..3 {
        env.reset(c, 0, None, 0).expect("reset");
        let mut steps = 0;
        loop {
            let r = env.step(&Action::do_nothing(&env.layout)).expect("step");
            steps += usize::from(r.obs.is_some());
            if r.done {
                break;
            }
        }
        longest = longest.max(steps);
    }
    assert!(
        longest > 100,
        "a do-nothing agent survives a while on generated scenarios ({longest})"
    );
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}
