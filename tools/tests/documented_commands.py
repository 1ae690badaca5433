"""Every command shown in the project's READMEs and docs (fenced sh / bash blocks), and how
tools/tests/test_documented_commands.py runs it at its smallest scale.

COMMANDS maps each documented command (backslash continuations joined, runs of blanks made one,
as `documented()` extracts it) to either
* ("run", CMD): CMD is the same command with its scale flags made small (episodes, epochs,
  steps) and its outputs sent to {tmp} (a scratch folder), or
* ("skip", REASON): not run, with the reason.
A command in the docs with no entry here fails the test (so new docs stay covered); an entry
whose command left the docs fails it too. {tmp} is the scratch folder, {bin} the release binary.
Shell variables the docs set (`P=.venv/bin/python`) are expanded before matching.
"""

P = ".venv/bin/python"
BIN = "./target/release/gridsentry"
TINY_PPO = "--epochs 1 --num-envs 2 --num-steps 40 --update-epochs 1 --num-minibatches 2 --max-steps 20 " \
           "--eval-split '' --progress false --tensorboard false"
TINY_TPPO = TINY_PPO + " --chunk-len 20 --memory-slots 24"
TINY_ADV = "--epochs 1 --num-envs 2 --num-steps 40 --update-epochs 1 --num-minibatches 2 --eval-split '' " \
           "--progress false --tensorboard false"

TRACK1_LINES = "62_58_180,62_63_160,48_50_136,48_53_141,41_48_131,39_41_121,43_44_125,44_45_126,34_35_110,54_58_154"

DOCS = ["README.md", "tools/py/README.md", "tools/train/README.md", "models/README.md", "docs/RESULTS.md",
        "docs/results/l2rpn_neurips_2020_track1.md", "docs/results/l2rpn_wcci_2022_dev.md",
        "docs/results/l2rpn_idf_2023.md", "docs/SCENARIOS.md"]

COMMANDS = {
    # README.md
    "bash tools/setup-python.sh && cargo run --release -- demo":
        ("run", f"{BIN} demo --steps 20 --no-record"),
    "./tools/test.sh": ("skip", "the whole test suite, which runs this test"),
    "gridsentry demo [--steps N] [--dataset DIR] [--adversary none|random|ADV.onnx] [--schedule paper|grid2op]":
        ("run", f"{BIN} demo --help"),
    "[--model M.onnx] [--ros2] [--no-iceoryx2] [--record DIR | --no-record]":
        ("skip", "continuation of the demo synopsis above"),
    "[--chronic NAME --start ROW] [--seed S] [--episodes N --split train|validation|test]":
        ("skip", "continuation of the demo synopsis above"),
    "[--config FILE] [--json]": ("skip", "continuation of the demo synopsis above"),
    "gridsentry run [--config FILE] [--model M.onnx] [--ros2] [--no-iceoryx2] [--record DIR] [--duration S] [--json]":
        ("run", f"{BIN} run --no-record --duration 0.2 --service-prefix doccmd/"),
    "gridsentry sim [--closed-loop | --open-loop] [--rate HZ] [--adversary …] [--steps N] [--chronic NAME] [--json]":
        ("run", f"{BIN} sim --no-record --steps 5 --service-prefix doccmd/"),
    # tools/py/README.md
    "bash tools/py/build_and_test.sh": ("skip", "builds and tests the bindings; tools/test.sh runs it"),
    ".venv/bin/pip install maturin": ("skip", "installs a package (network); tools/setup-python.sh does it"),
    "cd tools/py && CARGO_TARGET_DIR=target VIRTUAL_ENV=../../.venv ../../.venv/bin/maturin develop --release":
        ("skip", "a release build of the bindings (minutes); tools/py/build_and_test.sh runs it"),
    # tools/train/README.md
    f"{P} tools/train/ppo.py --epochs 1 --num-envs 2 --num-steps 100 --eval-split test --eval-episodes 1 "
    "--eval-adversaries none --run-dir runs/smoke/ppo":
        ("run", f"{P} tools/train/ppo.py {TINY_PPO} --run-dir {{tmp}}/ppo"),
    f"{P} tools/train/ppo_gtrxl.py --epochs 2000 --threads 2 --run-dir /tmp/gs/runs/tppo_full --out models/tppo.onnx "
    "--adversary none,random --adversary-weights 1,1 --eval-adversaries none,random --force":
        ("run", f"{P} tools/train/ppo_gtrxl.py {TINY_TPPO} --run-dir {{tmp}}/tppo --out {{tmp}}/tppo.onnx "
                "--adversary none,random --adversary-weights 1,1"),
    f"{P} tools/train/ppo.py --epochs 2000 --run-dir /tmp/gs/runs/ppo_full --out models/ppo.onnx "
    "--adversary none,random --adversary-weights 1,1 --eval-adversaries none,random --force":
        ("skip", "ppo.py with a subset of the adv_ppo line's flags (the adversary mix with weights), which runs "
                 "below at small scale"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/ppo.onnx --epochs 2000 --out models/adversary_train.onnx "
    "--eval-protagonists models/ppo.onnx,models/tppo.onnx --force":
        ("run", f"{P} tools/train/ppo_adversary.py --protagonist models/ppo.onnx {TINY_ADV} "
                "--run-dir {tmp}/adv --out {tmp}/adversary_train.onnx"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/adv_ppo.onnx --epochs 2000 --out models/adversary_test.onnx "
    "--eval-protagonists models/adv_ppo.onnx,models/ppo.onnx,models/tppo.onnx --force":
        ("skip", "the same script as the line above, another protagonist"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/adv_tppo_small.int8.onnx --protagonist-guard true "
    "--protagonist-config config/planner.toml --dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 "
    "--out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--num-envs 4 --num-steps 64 --threads 1 --seed 1 --eval-split test --eval-episodes 30 "
    "--epochs 239 --run-dir runs/adaptive_adv_planner --out models/adversary_adaptive.onnx":
        ("skip", "the same script against the guarded protagonist (its game: tools/tests/test_adversary_guarded.py; "
                 "an untracked dataset and its command: tools/tests/test_adversary_smoke.py)"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/adv_tppo_small.int8.onnx --protagonist-guard true "
    "--protagonist-config config/guard.toml --dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 "
    "--out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--num-envs 4 --num-steps 64 --threads 1 --seed 1 --eval-split test --eval-episodes 30 "
    "--epochs 239 --run-dir runs/adaptive_adv_guard --out models/adversary_adaptive_guard.onnx":
        ("skip", "the line above with the guard's config instead of the planner's"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/adv_tppo_planner_ft.onnx "
    "--dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 "
    "--out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--num-envs 4 --num-steps 64 --threads 1 --seed 1 --eval-split test --eval-episodes 30 "
    "--epochs 239 --run-dir runs/adaptive_adv_policy --out models/adversary_adaptive_policy.onnx":
        ("skip", "the same script against an unguarded protagonist, as the adversary_train line runs"),
    f"{P} tools/train/ppo.py --epochs 2000 --init-from models/ppo.onnx --out models/adv_ppo.onnx "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 "
    "--eval-adversaries none,random,models/adversary_test.onnx --force":
        ("run", f"{P} tools/train/ppo.py {TINY_PPO} --init-from models/ppo.onnx --run-dir {{tmp}}/adv_ppo "
                "--out {tmp}/adv_ppo.onnx --adversary none,random,models/adversary_train.onnx "
                "--adversary-weights 1,1,1"),
    f"{P} tools/train/ppo_gtrxl.py --epochs 2000 --threads 2 --init-from models/tppo.onnx --run-dir runs/adv_tppo_full "
    "--out models/adv_tppo.onnx --adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 "
    "--eval-adversaries none,random,models/adversary_test.onnx --force":
        ("skip", "ppo_gtrxl.py with --init-from: the full-width GTrXL (2.8 M weights) takes minutes per epoch "
                 "here even at the smallest rollout; ppo_gtrxl.py itself runs above"),
    f"{P} tools/train/ppo.py --epochs 2000 --out models/ablation/adv_ppo_scratch.onnx "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 "
    "--eval-adversaries none,random,models/adversary_test.onnx --force":
        ("skip", "ppo.py with the same flags as the adv_ppo line above, without --init-from"),
    f"{P} tools/train/ppo_gtrxl.py --epochs 81 --out models/ablation/adv_tppo_scratch.onnx "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 "
    "--eval-adversaries none,random,models/adversary_test.onnx --force":
        ("skip", "ppo_gtrxl.py with the flags of the lines above"),
    f"{P} tools/baselines/ppo_sb3.py --dataset /tmp/gen/rte_case14_realistic --iterations 300000 "
    "--out models/ppo_sb3 --force":
        ("skip", "stable-baselines3 inside grid2op on generated scenarios: not measured at small scale here"),
    f"{P} tools/train/make_parity_fixture.py --out tests/fixtures/policy --force":
        ("run", f"{P} tools/train/make_parity_fixture.py --steps 120 --out {{tmp}}/parity"),
    f"{P} tools/train/quantize.py --model models/tppo.onnx --force":
        ("skip", "quantize.py measures every setting on a validation rollout and times each (minutes)"),
    f"{P} tools/train/quantize.py --model models/adv_tppo.onnx --force":
        ("skip", "as the line above"),
    f"{P} tools/train/distill_gtrxl.py --teacher models/adv_tppo.onnx --epochs 250 --threads 2 "
    "--run-dir runs/adv_tppo_small --out models/adv_tppo_small.onnx --force":
        ("skip", "the teacher is the full-width GTrXL: minutes per epoch at any rollout size"),
    f"{P} tools/train/distill_gtrxl.py --teacher planner:models/adv_tppo_small.int8.onnx:config/planner.toml "
    "--init-from models/adv_tppo_small.onnx --dataset /tmp/gen/rte_case14_realistic --adversary-weights 1,2,2 "
    "--epochs 100 --max-wall-s 4000 --update-epochs 8 --beta-decay-epochs 30 --sample-prob 0.25 "
    "--run-dir runs/adv_tppo_planner --dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic "
    "--generate 180 --length 864 --out /tmp/gen/rte_case14_realistic --seed 0\"":
        ("run", f"{P} tools/train/distill_gtrxl.py --teacher planner:models/adv_tppo_small.int8.onnx:config/planner.toml "
                "--init-from models/adv_tppo_small.onnx --adversary-weights 1,2,2 " + TINY_ADV.replace(
                    "--num-minibatches 2", "--num-minibatches 2 --chunk-len 20 --max-steps 30")
                + " --run-dir {tmp}/distill_planner"),
    f"{P} tools/train/distill_gtrxl.py --teacher planner:models/adv_tppo_small.int8.onnx:config/planner.toml "
    "--init-from models/adv_tppo_small.onnx --dataset /tmp/gen/rte_case14_realistic --adversary-weights 1,2,2 "
    "--epochs 40 --max-wall-s 4000 --update-epochs 8 --beta-decay-epochs 30 --sample-prob 0.25 "
    "--run-dir runs/adv_tppo_planner_epoch40 --dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic "
    "--generate 180 --length 864 --out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--resume runs/adv_tppo_planner_epoch40/checkpoint.pt --out models/adv_tppo_planner.onnx":
        ("skip", "exports the run above's epoch-40 checkpoint (a copy the run does not keep); a planner "
                 "teacher's --resume: tools/tests/test_distill_smoke.py"),
    # tools/train/README.md: the adversarial fine-tuning of adv_tppo_planner
    f"{P} tools/train/ppo_gtrxl.py --init-from models/adv_tppo_planner.onnx --dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 --out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,2,2 --num-envs 16 --num-steps 500 "
    "--chunk-len 125 --num-minibatches 8 --update-epochs 4 --learning-rate 3e-4 --ent-coef 0.0 --clip-vloss false "
    "--critic-warmup-epochs 20 --epochs 20 --threads 1 --run-dir runs/ft_warm --eval-split \"\"":
        ("run", f"{P} tools/train/ppo_gtrxl.py --init-from models/adv_tppo_planner.onnx --critic-warmup-epochs 40 "
                f"--learning-rate 3e-4 --clip-vloss false {TINY_TPPO} --run-dir {{tmp}}/ft_warm"),
    f"{P} tools/train/ppo_gtrxl.py --init-from runs/ft_warm/checkpoint.pt --anchor-kl-coef 0.1 --dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 --out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 --num-envs 16 --num-steps 500 "
    "--chunk-len 125 --num-minibatches 8 --update-epochs 4 --learning-rate 1e-5 --ent-coef 0.0 --clip-vloss false "
    "--target-kl 0.01 --epochs 200 --checkpoint-every 10 --keep-checkpoints true --threads 1 --run-dir runs/ft_e "
    "--eval-split \"\"":
        ("run", f"{P} tools/train/ppo_gtrxl.py --init-from models/adv_tppo_planner.onnx --anchor-kl-coef 0.1 "
                "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 --learning-rate 1e-5 "
                f"--target-kl 0.01 --checkpoint-every 1 --keep-checkpoints true {TINY_TPPO} --run-dir {{tmp}}/ft_e"),
    f"{P} tools/train/select_checkpoint.py --run-dir runs/ft_e --dataset /tmp/gen/rte_case14_realistic --criterion targets":
        ("skip", "scores the run above's kept checkpoints; tools/tests/test_train_smoke.py runs it on a tiny run's"),
    f"{P} tools/train/ppo_gtrxl.py --init-from runs/ft_warm/checkpoint.pt --anchor-kl-coef 0.1 --dataset /tmp/gen/rte_case14_realistic "
    "--dataset-command \"gridsentry scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 --out /tmp/gen/rte_case14_realistic --seed 0\" "
    "--adversary none,random,models/adversary_train.onnx --adversary-weights 1,1,1 --num-envs 16 --num-steps 500 "
    "--chunk-len 125 --num-minibatches 8 --update-epochs 4 --learning-rate 1e-5 --ent-coef 0.0 --clip-vloss false "
    "--target-kl 0.01 --epochs 100 --checkpoint-every 10 --threads 1 --run-dir runs/adv_tppo_planner_ft_epoch100 "
    "--resume runs/adv_tppo_planner_ft_epoch100/checkpoint.pt --out models/adv_tppo_planner_ft.onnx "
    "--eval-split test --eval-adversaries none,random,models/adversary_test.onnx "
    "--model-id adv_tppo_planner_ft-rte_case14_realistic-366d0b06b364 --force":
        ("skip", "exports the run above's kept epoch-100 checkpoint, copied to its own run folder so that the "
                 "resume leaves the run's metrics alone, over the committed model; a fine-tune's --resume: "
                 "tools/tests/test_train_smoke.py"),
    "mkdir -p runs && cp -r models/checkpoints/adv_tppo_full runs/":
        ("skip", "history: the block says its checkpoint folder is gone since the run finished"),
    f"{P} tools/train/ppo_gtrxl.py --epochs 2000 --threads 2 --init-from models/tppo.onnx --run-dir runs/adv_tppo_full "
    "--out runs/adv_tppo_full/model.onnx --adversary none,random,models/adversary_train.onnx "
    "--adversary-weights 1,1,1 --eval-adversaries none,random,models/adversary_test.onnx "
    "--resume runs/adv_tppo_full/checkpoint.pt":
        ("skip", "resumes the checkpoint of the line above, which is gone"),
    "unshare -n sh -c 'ip link set lo up && exec .venv/bin/python tools/train/ppo.py --workers 2 "
    "--envs-per-worker 2 --epochs 2000 --run-dir runs/ppo_ray'":
        ("skip", "starts a local Ray instance (tens of seconds here): tools/tests/test_ray_rollout.py runs "
                 "ppo.py on Ray workers at small scale"),
    f"{P} tools/train/ppo.py --workers 2 --envs-per-worker 2 --epochs 2000 --run-dir runs/ppo_ray":
        ("skip", "the line above without unshare (Ray's servers would listen on every interface)"),
    f"{P} tools/train/ppo.py --workers 2 --envs-per-worker 2 --ray-address inprocess --epochs 50":
        ("run", f"{P} tools/train/ppo.py --workers 2 --envs-per-worker 1 --ray-address inprocess {TINY_PPO} "
                "--run-dir {tmp}/ppo_inprocess"),
    f"{P} tools/train/ppo.py --workers 2 --envs-per-worker 1 --ray-address inprocess --epochs 1 --num-envs 2 "
    "--num-steps 100 --eval-split \"\" --run-dir runs/smoke/ppo_workers":
        ("run", f"{P} tools/train/ppo.py --workers 2 --envs-per-worker 1 --ray-address inprocess {TINY_PPO} "
                "--run-dir {tmp}/ppo_workers"),
    f"{P} tools/train/ppo_gtrxl.py --workers 2 --envs-per-worker 1 --ray-address inprocess --epochs 1 --num-envs 2 "
    "--num-steps 80 --chunk-len 40 --eval-split \"\" --run-dir runs/smoke/tppo_workers":
        ("run", f"{P} tools/train/ppo_gtrxl.py --workers 2 --envs-per-worker 1 --ray-address inprocess {TINY_TPPO} "
                "--run-dir {tmp}/tppo_workers"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/ppo.onnx --workers 2 --envs-per-worker 1 "
    "--ray-address inprocess --epochs 1 --num-envs 2 --num-steps 16 --eval-split \"\" --run-dir runs/smoke/adv_workers":
        ("run", f"{P} tools/train/ppo_adversary.py --protagonist models/ppo.onnx --workers 2 --envs-per-worker 1 "
                f"--ray-address inprocess {TINY_ADV} --run-dir {{tmp}}/adv_workers"),
    f"{P} tools/train/distill_gtrxl.py --teacher runs/smoke/tppo_workers/checkpoint.pt --workers 2 "
    "--envs-per-worker 1 --ray-address inprocess --epochs 1 --num-envs 2 --num-steps 80 --chunk-len 40 "
    "--eval-split \"\" --run-dir runs/smoke/distill_workers":
        ("run", f"{P} tools/train/distill_gtrxl.py --teacher {{tmp}}/tppo_workers/checkpoint.pt --workers 2 "
                "--envs-per-worker 1 --ray-address inprocess --epochs 1 --num-envs 2 --num-steps 40 --chunk-len 20 "
                "--update-epochs 1 --eval-split '' --progress false --tensorboard false --run-dir {tmp}/distill_workers"),
    "unshare -n sh -c 'ip link set lo up && exec .venv/bin/python tools/train/ppo_gtrxl.py --workers 2 "
    "--envs-per-worker 2 --epochs 2000 --run-dir runs/tppo_ray'":
        ("skip", "a local Ray instance at full scale: tools/tests/test_ray_learners.py runs ppo_gtrxl.py on Ray "
                 "workers at small scale"),
    "unshare -n sh -c 'ip link set lo up && exec .venv/bin/python tools/train/ppo_adversary.py --protagonist "
    "models/ppo.onnx --workers 2 --envs-per-worker 2 --epochs 2000 --run-dir runs/adversary_ray'":
        ("skip", "as the line above, ppo_adversary.py (tools/tests/test_ray_learners.py)"),
    "unshare -n sh -c 'ip link set lo up && exec .venv/bin/python tools/train/distill_gtrxl.py --teacher "
    "models/adv_tppo.onnx --workers 2 --envs-per-worker 4 --epochs 250 --run-dir runs/distill_ray'":
        ("skip", "as the line above, distill_gtrxl.py (tools/tests/test_ray_learners.py); the full-width teacher "
                 "takes minutes per epoch"),
    f"{P} tools/train/ppo_gtrxl.py --workers 8 --envs-per-worker 1 --ray-address HEAD_IP:6379 --epochs 2000 "
    "--run-dir runs/tppo_cluster":
        ("skip", "joins the cluster of the ray start lines"),
    f"{P} tools/train/ppo_adversary.py --protagonist models/ppo.onnx --workers 8 --envs-per-worker 4 "
    "--ray-address HEAD_IP:6379 --epochs 2000 --run-dir runs/adversary_cluster":
        ("skip", "joins the cluster of the ray start lines"),
    f"{P} tools/train/distill_gtrxl.py --teacher models/adv_tppo.onnx --workers 8 --envs-per-worker 1 "
    "--ray-address HEAD_IP:6379 --epochs 250 --run-dir runs/distill_cluster":
        ("skip", "joins the cluster of the ray start lines"),
    'unshare -n sh -c "ip link set lo up && exec .venv/bin/python tools/train/ppo.py --dataset '
    f'data/l2rpn_neurips_2020_track1 --chronics Scenario_august_dummy --workers 2 --envs-per-worker 2 --adversary '
    f'none,random --adversary-weights 1,1 --schedule grid2op --attack-lines {TRACK1_LINES} --epochs 0 --max-wall-s '
    '2400 --checkpoint-every 5 --eval-split train --eval-episodes 2 --eval-adversaries dataset,none --run-dir '
    'runs/ppo_track1 --out models/ppo_track1.onnx --force"':
        ("run", f"{P} tools/train/ppo.py --dataset data/l2rpn_neurips_2020_track1 --chronics Scenario_august_dummy "
                "--workers 2 --envs-per-worker 1 --ray-address inprocess --adversary none,random --adversary-weights "
                f"1,1 --schedule grid2op --attack-lines {TRACK1_LINES} {TINY_PPO} --run-dir {{tmp}}/ppo_track1_smoke"),
    f"{P} tools/train/evaluate_seeds.py --model models/ppo_track1.onnx --split train --episodes 2 --seeds 0,1,2,3,4 "
    "--adversaries dataset,none --force":
        ("run", f"cp models/ppo_track1.onnx models/ppo_track1.json {{tmp}}/ && {P} tools/train/evaluate_seeds.py "
                "--model {tmp}/ppo_track1.onnx --split train --episodes 1 --seeds 0 --adversaries none"),
    "mkdir -p runs && cp -r models/checkpoints/ppo_track1 runs/":
        ("skip", "copies the checkpoint for the resume line below, whose small run copies it under {tmp}"),
    'unshare -n sh -c "ip link set lo up && exec .venv/bin/python tools/train/ppo.py --dataset '
    f'data/l2rpn_neurips_2020_track1 --chronics Scenario_august_dummy --workers 2 --envs-per-worker 2 --adversary '
    f'none,random --adversary-weights 1,1 --schedule grid2op --attack-lines {TRACK1_LINES} --epochs 0 --max-wall-s '
    '4800 --checkpoint-every 5 --eval-split train --eval-episodes 2 --eval-adversaries dataset,none --run-dir '
    'runs/ppo_track1 --out runs/ppo_track1/model.onnx --resume runs/ppo_track1/checkpoint.pt"':
        ("run", f"cp -r models/checkpoints/ppo_track1 {{tmp}}/ && {P} tools/train/ppo.py --dataset "
                "data/l2rpn_neurips_2020_track1 --chronics Scenario_august_dummy --workers 2 --envs-per-worker 1 "
                "--ray-address inprocess --adversary none,random --adversary-weights 1,1 --schedule grid2op "
                f"--attack-lines {TRACK1_LINES} --epochs 126 --num-envs 2 --num-steps 40 --update-epochs 1 "
                "--eval-split '' --progress false --tensorboard false --run-dir {tmp}/ppo_track1 "
                "--resume {tmp}/ppo_track1/checkpoint.pt"),
    ".venv/bin/ray start --head --node-ip-address HEAD_IP --port 6379 --num-cpus 2 --include-dashboard false":
        ("skip", "a cluster of other machines (HEAD_IP, NODE_IP); the Ray test starts a two-node cluster itself"),
    ".venv/bin/ray start --address HEAD_IP:6379 --node-ip-address NODE_IP --num-cpus 2":
        ("skip", "as the line above"),
    f"{P} tools/train/ppo.py --workers 8 --envs-per-worker 4 --ray-address HEAD_IP:6379 --epochs 2000 "
    "--num-steps 250 --run-dir runs/ppo_cluster":
        ("skip", "joins the cluster of the lines above"),
    ".venv/bin/ray stop": ("skip", "stops the cluster of the lines above"),
    # docs/RESULTS.md
    "cargo build --release": ("skip", "the build this test runs on"),
    f"{BIN} scenarios --dataset data/rte_case14_realistic --generate 180 --length 864 "
    "--out /tmp/gen/rte_case14_realistic --seed 0":
        ("run", f"{BIN} scenarios --dataset data/rte_case14_realistic --generate 6 --length 864 "
                "--out {tmp}/gen/rte_case14_realistic --seed 0"),
    f"{P} tools/eval_table.py --dataset /tmp/gen/rte_case14_realistic --episodes 30 --out docs/results/generated "
    "--label \"rte_case14_realistic, 180 generated scenarios (seed 0)\" --force":
        ("run", f"{P} tools/eval_table.py --dataset {{tmp}}/gen/rte_case14_realistic --episodes 1 --only DoNothing "
                "--random-seeds 0 --out {tmp}/table --label smoke --quiet"),
    f"{P} tools/grid2op_table.py --dataset /tmp/gen/rte_case14_realistic --out docs/results/generated "
    "--update-card --force":
        ("run", f"{P} tools/grid2op_table.py --dataset {{tmp}}/gen/rte_case14_realistic "
                "--episodes-from {tmp}/table/table.json --only DoNothing --out {tmp}/g2t --quiet"),
    f"{P} tools/attack_bound.py --dataset /tmp/gen/rte_case14_realistic --episodes 30 "
    "--margins 0,0.05,0.10,0.15 --out docs/results/generated --force --verify 30 --verify-grid2op 30 --pairs 3":
        ("run", f"{P} tools/attack_bound.py --dataset {{tmp}}/gen/rte_case14_realistic --episodes 1 "
                "--margins 0,0.15 --out {tmp}/bound --verify 1 --verify-grid2op 1 --pairs 1"),
    f"{P} tools/attack_bound.py --dataset /tmp/gen/rte_case14_realistic --episodes 30 "
    "--margins 0,0.05,0.10,0.15 --schedule grid2op --target 830 --out docs/results/generated --force":
        ("run", f"{P} tools/attack_bound.py --dataset {{tmp}}/gen/rte_case14_realistic --episodes 1 "
                "--margins 0,0.15 --schedule grid2op --target 830 --out {tmp}/bound"),
    f"{P} tools/attack_matrix.py --dataset /tmp/gen/rte_case14_realistic "
    "--agents \"planner=models/adv_tppo_small.int8.onnx --guard --config config/planner.toml\" "
    "\"guard=models/adv_tppo_small.int8.onnx --guard --config config/guard.toml\" "
    "\"policy=models/adv_tppo_planner_ft.onnx\" \"DoNothing=do-nothing\" "
    "--attackers models/adversary_test.onnx models/adversary_adaptive.onnx "
    "models/adversary_adaptive_guard.onnx models/adversary_adaptive_policy.onnx "
    "--json docs/results/generated/attack_matrix.json > docs/results/generated/attack_matrix.md":
        ("run", f"{P} tools/attack_matrix.py --dataset {{tmp}}/gen/rte_case14_realistic --agents DoNothing=do-nothing "
                "--attackers models/adversary_test.onnx models/adversary_adaptive_guard.onnx --episodes 1 "
                "--json {tmp}/matrix.json"),
    # tools/train/README.md: imitate_greedy
    f"{BIN} scenarios --dataset data/l2rpn_wcci_2022_dev --generate 100 --length 2016 --method days "
    "--forecast-error --seed 0 --out runs/scenarios/week-csv/l2rpn_wcci_2022_dev":
        ("run", f"{BIN} scenarios --dataset data/l2rpn_wcci_2022_dev --generate 2 --length 2016 "
                "--method days --forecast-error --seed 0 --out {tmp}/week-csv/l2rpn_wcci_2022_dev"),
    f"nice -n 10 {P} tools/train/imitate_greedy.py --max-wall-s 2100 --steps-per-epoch 500 "
    "--run-dir runs/imitate_greedy_wcci --out models/imitate_greedy_wcci.onnx --force":
        ("run", f"{P} tools/train/imitate_greedy.py --dataset data/l2rpn_wcci_2022_dev --episode-length 288 "
                "--epochs 1 --steps-per-epoch 20 --eval-split '' --tensorboard false --run-dir {tmp}/imitate_greedy"),
    # docs/SCENARIOS.md
    f"{BIN} scenarios --dataset data/l2rpn_neurips_2020_track1 --generate 100 --length 2016 --method days "
    "--forecast-error --compress --seed 0 --out runs/scenarios/week/l2rpn_neurips_2020_track1":
        ("run", f"{BIN} scenarios --dataset data/l2rpn_neurips_2020_track1 --generate 2 --length 2016 "
                "--method days --forecast-error --compress --seed 0 --out {tmp}/week/l2rpn_neurips_2020_track1"),
    f"{BIN} scenarios --dataset data/l2rpn_wcci_2022_dev --generate 100 --length 2016 --method days "
    "--forecast-error --compress --seed 0 --out runs/scenarios/week/l2rpn_wcci_2022_dev":
        ("run", f"{BIN} scenarios --dataset data/l2rpn_wcci_2022_dev --generate 2 --length 2016 "
                "--method days --forecast-error --compress --seed 0 --out {tmp}/week/l2rpn_wcci_2022_dev"),
    f"{BIN} scenarios --dataset data/l2rpn_icaps_2021 --generate 100 --length 2016 --method days "
    "--forecast-error --compress --seed 0 --out runs/scenarios/week/l2rpn_icaps_2021":
        ("run", f"{BIN} scenarios --dataset data/l2rpn_icaps_2021 --generate 2 --length 2016 "
                "--method days --forecast-error --compress --seed 0 --out {tmp}/week/l2rpn_icaps_2021"),
    f"{BIN} scenarios --dataset data/l2rpn_idf_2023 --generate 100 --length 2016 --method days "
    "--forecast-load-sigma 0.0226 --compress --seed 0 --out runs/scenarios/week/l2rpn_idf_2023":
        ("run", f"{BIN} scenarios --dataset data/l2rpn_idf_2023 --generate 1 --length 2016 "
                "--method days --forecast-load-sigma 0.0226 --compress --seed 0 --out {tmp}/week/l2rpn_idf_2023"),
    f"{BIN} scenarios --dataset runs/scenarios/week/l2rpn_neurips_2020_track1 --length 2016 --split test":
        ("run", f"{BIN} scenarios --dataset {{tmp}}/week/l2rpn_neurips_2020_track1 --length 2016 --split test"),
    f"{BIN} scenarios --dataset runs/scenarios/week/l2rpn_idf_2023 --write-manifest":
        ("run", f"{BIN} scenarios --dataset {{tmp}}/week/l2rpn_neurips_2020_track1 --write-manifest"),
}

# Commands in the order they must run (later ones read what earlier ones wrote under {tmp}).
ORDER = [
    "tools/train/ppo_gtrxl.py --workers 2 --envs-per-worker 1",
    "tools/train/distill_gtrxl.py --teacher {tmp}/tppo_workers",
    "scenarios --dataset data/rte_case14_realistic --generate",
    "tools/eval_table.py",
    "tools/grid2op_table.py",
    "--schedule grid2op --target 830",
    "tools/attack_bound.py",
    "tools/attack_matrix.py",
    "--out {tmp}/week/l2rpn_neurips_2020_track1",
    "--out {tmp}/week/l2rpn_wcci_2022_dev",
    "week/l2rpn_neurips_2020_track1 --length 2016 --split test",
    "week/l2rpn_neurips_2020_track1 --write-manifest",
]
