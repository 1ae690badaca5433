//! Maintenance semantics measured in grid2op 1.12.6 (spec §3.7) on a copy of the sandbox with
//! line 3 in maintenance on rows 10–14 of chronic 0000.

use std::path::{Path, PathBuf};

use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;
use serde_json::json;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("read_dir") {
        let e = e.expect("entry");
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy");
        }
    }
}

#[test]
fn maintenance_matches_grid2op() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox");
    let dir = std::env::temp_dir().join(format!("gridsentry-maint-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    copy_dir(&src, &dir);
    let ds = grid2op::load(&dir).expect("copy loads");
    let names: Vec<String> = ds.network.branches.iter().map(|b| b.name.clone()).collect();
    let mut text = names.join(";") + "\n";
    for row in 0..576 {
        let cells: Vec<&str> = (0..20)
            .map(|l| {
                if l == 3 && (10..=14).contains(&row) {
                    "1"
                } else {
                    "0"
                }
            })
            .collect();
        text += &(cells.join(";") + "\n");
    }
    std::fs::write(ds.chronics[0].join("maintenance.csv"), text).expect("write maintenance");
    let ds = grid2op::load(&dir).expect("with maintenance");
    let mut env = Env::new(ds).expect("env");
    let obs = env.reset(0, 0, None, 0).expect("reset");
    assert_eq!(
        (
            obs.time_next_maintenance[3],
            obs.duration_next_maintenance[3]
        ),
        (10, 5)
    );
    let nothing = Action::do_nothing(&env.layout);
    let reconnect = Action::from_grid2op(
        &json!({"set_line_status": [[3, 1]]}),
        &env.layout,
        &env.base,
    )
    .expect("action");
    for t in 1..=16 {
        let act = if [12, 15, 16].contains(&t) {
            &reconnect
        } else {
            &nothing
        };
        let r = env.step(act).expect("step");
        let o = r.obs.as_ref().expect("no game over");
        match t {
            1..=9 => assert_eq!(o.time_next_maintenance[3], 10 - t, "t={t}"),
            10 => {
                assert!(!o.line_status[3], "t=10: forced off");
                assert_eq!(
                    (o.time_next_maintenance[3], o.duration_next_maintenance[3]),
                    (0, 5)
                );
                assert_eq!(o.time_before_cooldown_line[3], 5);
            }
            11..=14 => {
                assert_eq!(o.duration_next_maintenance[3], 15 - t, "t={t}");
                assert_eq!(o.time_before_cooldown_line[3], 15 - t, "t={t}");
                assert_eq!(
                    r.info.is_illegal,
                    t == 12,
                    "t={t}: reconnecting during maintenance is illegal"
                );
            }
            15 => {
                assert_eq!(
                    (o.time_next_maintenance[3], o.duration_next_maintenance[3]),
                    (-1, 0)
                );
                assert_eq!(o.time_before_cooldown_line[3], 0);
                assert!(
                    r.info.is_illegal,
                    "t=15: still illegal (cooldown 1 in the last obs)"
                );
                assert!(!o.line_status[3], "t=15: the line stays out");
            }
            16 => {
                assert!(!r.info.is_illegal, "t=16: legal");
                assert!(o.line_status[3], "t=16: reconnected");
            }
            _ => {}
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
