"""The prepared training scripts (deploy/): one set of dataset recipes (deploy/datasets.sh), shared by the CPU
stage and the GPU run, each a valid `sogmp sim` command line."""
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from sogmp_ros.cli.main import build_parser

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = ["deploy/cpu/train_sogmp_pp_stage.sh", "deploy/gpu/train_sogmp_pp.sh", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh", "deploy/gpu/session.sh"]


def recipes():
    """{name: argv of `sogmp sim`} from deploy/datasets.sh, with SOGMP=echo (nothing runs)."""
    out = subprocess.run(["bash", "-c", '. deploy/datasets.sh; for n in $SIM_DATASETS; do echo "$n $(sim_dataset $n '
                          'OUT/$n 2)"; done'], cwd=REPO, env={**os.environ, "SOGMP": "echo"},
                         capture_output=True, text=True, check=True)
    return {line.split()[0]: shlex.split(line)[1:] for line in out.stdout.splitlines()}


def test_every_dataset_recipe_is_a_valid_sim_command():
    r = recipes()
    assert {"office_legs", "lobby", "sim_urg", "heldout_indoor_rplidar"} <= set(r)
    for name, argv in r.items():
        assert argv[0] == "sim", name
        args = build_parser("sim").parse_args(argv)
        assert str(args.out) == f"OUT/{name}" and args.workers == 2 and args.frames >= 300, name
    assert build_parser("sim").parse_args(r["office_legs"]).seed == 43        # the shipped mix, session 5


def test_an_unknown_recipe_is_an_error():
    p = subprocess.run(["bash", "-c", ". deploy/datasets.sh; sim_dataset nope OUT 2"], cwd=REPO,
                       env={**os.environ, "SOGMP": "echo"}, capture_output=True, text=True)
    assert p.returncode == 1 and "unknown dataset nope" in p.stderr


@pytest.mark.parametrize("script", SCRIPTS)
def test_the_training_scripts_take_their_data_from_the_shared_recipes(script):
    text = (REPO / script).read_text()
    assert ". deploy/datasets.sh" in text and "sim_dataset " in text
    assert "sim --scenario" not in text, "a dataset recipe belongs in deploy/datasets.sh"


def test_the_baseline_stage_trains_the_steps_left_of_the_budget_and_evaluates(tmp_path):
    """deploy/cpu/train_baseline_stage.sh with SOGMP=echo: each command it would run parses with the CLI, a stage
    warm-starts from the committed model and trains only the steps its card has not done, none when it is done."""
    (tmp_path / "m.json").write_text('{"total_steps": 700}')
    (tmp_path / "m.pt").write_bytes(b"")
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(tmp_path / "o"), "SEED": "7",
           "INIT": str(tmp_path / "m.pt")}
    p = subprocess.run(["bash", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True, check=True)
    assert "sim --scenario lobby" in p.stdout                       # the missing lobby set from its recipe
    argv = shlex.split((tmp_path / "o" / "train_deeptracking.log").read_text())
    args = build_parser("train").parse_args(argv)
    assert (argv[0], args.model, args.steps, args.init, args.seed, args.lr) == (
        "train", "deeptracking", 800, str(tmp_path / "m.pt"), 7, 1e-3)
    for name, windows in (("eval48.log", 48), ("eval1000.log", 1000)):
        argv = shlex.split((tmp_path / "o" / name).read_text())
        args = build_parser("eval").parse_args(argv)
        assert argv[0] == "eval" and args.max_windows == windows and args.model[0].endswith("deeptracking.pt")
    (tmp_path / "m.json").write_text('{"total_steps": 1500}')
    p = subprocess.run(["bash", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True, check=True)
    assert "nothing to train" in p.stdout


def test_the_baseline_stage_resumes_a_surviving_checkpoint_exactly(tmp_path):
    """A previous stage's fp32 checkpoint at $OUT/$MODEL.ckpt is resumed (--resume, the run's total --steps, the
    checkpoint's own seed so the data order carries on) instead of warm-starting from the committed model."""
    import torch
    out = tmp_path / "o"
    out.mkdir()
    torch.save({"step": 776, "config": {"seed": 3}}, out / "deeptracking.ckpt")
    (tmp_path / "m.json").write_text('{"total_steps": 700}')
    (tmp_path / "m.pt").write_bytes(b"")
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(out), "SEED": "7",
           "INIT": str(tmp_path / "m.pt"), "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    p = subprocess.run(["bash", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True, check=True)
    assert "776 of 1500 steps done, this stage trains up to 724" in p.stdout
    argv = shlex.split((out / "train_deeptracking.log").read_text())
    args = build_parser("train").parse_args(argv)
    assert (args.resume, args.init, args.steps, args.seed, args.out) == (True, None, 1500, 3, str(out / "deeptracking.ckpt"))
    torch.save({"step": 1500, "config": {"seed": 3}}, out / "deeptracking.ckpt")
    p = subprocess.run(["bash", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True, check=True)
    assert "nothing to train" in p.stdout
    (out / "deeptracking.ckpt").write_bytes(b"not a checkpoint")
    p = subprocess.run(["bash", "deploy/cpu/train_baseline_stage.sh",
           "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True)
    assert p.returncode == 1 and "is not a training checkpoint" in p.stdout


def test_the_scenario_shards_evaluate_fig3s_models_on_their_chunks_of_the_same_windows(tmp_path):
    """deploy/cpu/fig3_scenarios.sh with SOGMP=echo: the outdoor set from its recipe, the session-8 SOGMP models
    taken out of git, and one `sogmp eval` shard of the 1,000 windows that the CLI parses; a bad scenario is refused."""
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(tmp_path / "o"), "SCEN": "outdoor",
           "SHARD": "1/4"}
    p = subprocess.run(["bash", "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env=env, capture_output=True, text=True,
                       check=True)
    sim, ev = p.stdout.splitlines()
    assert build_parser("sim").parse_args(shlex.split(sim)).scenario == "outdoor"
    argv = shlex.split(ev)
    args = build_parser("eval").parse_args(argv)
    assert (argv[0], args.shard, args.max_windows, args.samples, args.split, args.resume) == (
        "eval", "1/4", 1000, 32, "test", True)
    assert [Path(m).name for m in args.model] == ["sogmp_1500.pt", "sogmp_pp_2000.pt", "sogmp_nemc.pt",
                                                  "deeptracking.pt", "last-frame", "local-map", "last-or-map"]
    assert args.out.endswith("fig3_outdoor1000_shard1of4")
    for name, shipped in (("sogmp_1500.pt", "sogmp.pt"), ("sogmp_pp_2000.pt", "sogmp_pp.pt")):   # deploy/fig3_models.sh
        want = subprocess.run(["git", "show", f"060cec9:models/{shipped}"], cwd=REPO, capture_output=True, check=True)
        assert len(want.stdout) > 1e6 and (tmp_path / "o" / name).read_bytes() == want.stdout
    p = subprocess.run(["bash", "deploy/cpu/fig3_scenarios.sh"], cwd=REPO, env={**env, "SCEN": "moon"},
                       capture_output=True, text=True)
    assert p.returncode == 2 and "SCEN must be outdoor or indoor" in p.stderr


def test_the_gpu_session_trains_the_uncommittable_baselines_and_evaluates_fig3s_windows(tmp_path):
    """deploy/gpu/session.sh with SOGMP=echo: each command it would run parses with the CLI; the baselines train
    on SOGMP's budget (PhyDNet by default, MODELS= adds ConvLSTM), and every world is evaluated on the 1,000
    windows of the committed CPU tables, on the GPU with the last frame (the per-window check of
    `sogmp eval --merge`) and the last frame alone on the CPU."""
    work, out = tmp_path / "w", tmp_path / "o"
    work.mkdir()
    for m in ("phydnet", "convlstm"):
        (work / f"{m}.pt").write_bytes(b"")          # what training would export (echo exports nothing)
    env = {**os.environ, "SOGMP": "echo", "WORK": str(work), "OUT": str(out), "DEVICE": "cuda-dry",
           "MODELS": "phydnet convlstm"}
    subprocess.run(["bash", "deploy/gpu/session.sh"], cwd=REPO, env=env, capture_output=True, text=True, check=True)
    for m in ("phydnet", "convlstm"):
        a = build_parser("train").parse_args(shlex.split((work / f"train_{m}.log").read_text()))
        assert (a.model, a.steps, a.batch_size, a.lr, a.seed, a.data) == (m, 1500, 16, 1e-3, 0, [f"{work}/lobby"])
        assert a.device == "cuda-dry" and 0 < a.time_limit < 560 and a.precision == "bf16"
    for w in ("lobby", "outdoor", "indoor"):
        sim = shlex.split((work / f"sim_{w}.log").read_text())
        assert build_parser("sim").parse_args(sim).scenario == w
        gpu = build_parser("eval").parse_args(shlex.split((work / f"eval_{w}.log").read_text()))
        cpu = build_parser("eval").parse_args(shlex.split((work / f"eval_{w}_cpu_last.log").read_text()))
        assert gpu.model == [f"{work}/phydnet.pt", f"{work}/convlstm.pt", "last-frame"] and cpu.model == ["last-frame"]
        for a in (gpu, cpu):     # the protocol of docs/eval/fig3_*1000
            assert (a.split, a.horizons, a.samples, a.max_windows, a.seed) == ("test", 10, 32, 1000, 0)
        assert (gpu.device, cpu.device) == ("cuda-dry", "cpu") and gpu.precision == "bf16"
    assert (out / "session.log").exists() and (out / "fig3_gpu.tar.gz").exists()
    # by default PhyDNet alone: ConvLSTM's committed command retrains session 7's model on the CPU (session 27)
    work2 = tmp_path / "w2"
    work2.mkdir()
    (work2 / "phydnet.pt").write_bytes(b"")
    env = {k: v for k, v in env.items() if k != "MODELS"} | {"WORK": str(work2), "OUT": str(tmp_path / "o2")}
    subprocess.run(["bash", "deploy/gpu/session.sh"], cwd=REPO, env=env | {"PREC": "fp32"}, capture_output=True,
                   text=True, check=True)
    assert (work2 / "train_phydnet.log").exists() and not (work2 / "train_convlstm.log").exists()
    # PREC=fp32 (a CPU dry run on a CPU without native bf16, session 35) reaches training and evaluation
    assert build_parser("train").parse_args(shlex.split((work2 / "train_phydnet.log").read_text())).precision == "fp32"
    assert build_parser("eval").parse_args(shlex.split((work2 / "eval_lobby.log").read_text())).precision == "fp32"
    # a world not simulated within DATA_S is stopped and left out; without the lobby nothing trains
    fake = tmp_path / "sogmp"
    fake.write_text('#!/bin/bash\ncase " $* " in *" sim --scenario lobby "*) sleep 60 ;; esac\necho "$@"\n')
    fake.chmod(0o755)
    work3, out3 = tmp_path / "w3", tmp_path / "o3"
    env = env | {"SOGMP": str(fake), "WORK": str(work3), "OUT": str(out3), "DATA_S": "3"}
    subprocess.run(["bash", "deploy/gpu/session.sh"], cwd=REPO, env=env, capture_output=True, text=True, check=True,
                   timeout=50)
    log = (out3 / "session.log").read_text()
    assert "lobby rc 124; outdoor rc 0; indoor rc 0;" in log and "no lobby data: nothing to train" in log
    assert not (work3 / "train_phydnet.log").exists() and not (work3 / "eval_lobby_cpu_last.log").exists()
    assert (work3 / "eval_outdoor_cpu_last.log").exists() and (work3 / "eval_indoor_cpu_last.log").exists()


def _data_mix(args) -> list[tuple[str, float]]:
    return [(Path(d).name, w) for d, w in zip(args.data, args.weight)]


def test_the_gpu_stage_trains_the_cpu_stages_recipe_and_runs_the_shipping_rules_checks(tmp_path):
    """deploy/gpu/train_sogmp_pp.sh with SOGMP=echo: each command parses with the CLI; the generic stage warm-starts
    from the shipped model with the mix and terms of the CPU stage that made it (session 30: SKID=2 SSIM=300 GAP=2
    off-map, the same --data / --weight list from deploy/datasets.sh), after a 40-step probe; the fine-tune starts
    from the new model; the checks are session 31's rule: every window of mines_exp1 with auto poses, the lobby's
    1,000 windows in four shards, the held-out sensor's 48."""
    work, out = tmp_path / "w", tmp_path / "o"
    out.mkdir()
    for m in ("sogmp_pp_gpu.pt", "sogmp_pp_mines_gpu.pt"):
        (out / m).write_bytes(b"")                    # what training would export (echo exports nothing)
    env = {**os.environ, "SOGMP": "echo", "REMATCH": "echo", "WORK": str(work), "OUT": str(out), "DEVICE": "cuda-dry"}
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, env=env, capture_output=True, text=True,
                   check=True)
    parse = lambda verb, log: build_parser(verb).parse_args(shlex.split((work / log).read_text()))
    probe, gen, ft = parse("train", "probe.log"), parse("train", "generic.log"), parse("train", "ft.log")
    # the CPU stage's generic command with the same recipe
    d = tmp_path / "d"
    for name in ("office_skid_sm", "lobby_skid_sm"):
        (d / name).mkdir(parents=True)
    cpu_env = {**os.environ, "SOGMP": "echo", "D": str(d), "OUT": str(tmp_path / "c"), "STEPS": "500", "FT_STEPS": "0",
               "SSIM": "300", "SKID": "2", "GAP": "2", "GAP_NEAR": "off-map", "REPLAY_POSES": "auto"}
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env, capture_output=True,
                   text=True, check=True)
    cpu = build_parser("train").parse_args(shlex.split((tmp_path / "c" / "train.log").read_text()))
    assert _data_mix(gen) == _data_mix(cpu) and len(gen.data) == 7
    assert cpu.init == "models/sogmp_pp.pt"                     # INIT (session 33) warm-starts from another model
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env | {
        "INIT": "ck/s31.pt", "OUT": str(tmp_path / "c2")}, capture_output=True, text=True, check=True)
    c2 = build_parser("train").parse_args(shlex.split((tmp_path / "c2" / "train.log").read_text()))
    assert c2.init == "ck/s31.pt" and cpu.skip_context == 0
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env | {
        "CTX": "24", "TRAIN_ONLY": "skip.context.", "OUT": str(tmp_path / "c3")}, capture_output=True, text=True,
        check=True)                                             # CTX and TRAIN_ONLY (session 41)
    c3 = build_parser("train").parse_args(shlex.split((tmp_path / "c3" / "train.log").read_text()))
    assert (c3.skip_context, c3.train_only, cpu.train_only) == (24, ["skip.context."], None)
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env | {
        "SSIM": "1000", "OBJ": "4", "SPARE": "1", "OUT": str(tmp_path / "c4")}, capture_output=True, text=True,
        check=True)                                             # SPARE (session 42)
    c4 = build_parser("train").parse_args(shlex.split((tmp_path / "c4" / "train.log").read_text()))
    assert (c4.ssim_spare_objects, c4.ssim_weight, cpu.ssim_spare_objects) == (True, 1000, False)
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env | {
        "MAP": "3", "OUT": str(tmp_path / "c5")}, capture_output=True, text=True, check=True)     # MAP (session 43)
    c5 = build_parser("train").parse_args(shlex.split((tmp_path / "c5" / "train.log").read_text()))
    assert (c5.map_weight, cpu.map_weight) == (3, 0)
    subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=cpu_env | {
        "PUB": "1", "TRAIN_ONLY": "pub.", "FT_STEPS": "10", "OUT": str(tmp_path / "c6")}, capture_output=True, text=True,
        check=True)                                             # PUB (session 44): its fine-tune trains pub. alone
    c6, c6ft = (build_parser("train").parse_args(shlex.split((tmp_path / "c6" / f).read_text()))
                for f in ("train.log", "ft.log"))
    assert (c6.publisher, c6.train_only, c6ft.train_only, c6ft.init) == (True, ["pub."], ["pub."], str(tmp_path / "c6" / "sogmp_pp.pt"))
    assert "steps from ck/s31.pt" in (tmp_path / "c2" / "stage.log").read_text()
    assert {Path(x).parent for x in gen.data} == {work}
    for a in (probe, gen):
        assert (a.init, a.model, a.skip, a.ssim_weight, a.gap_weight, a.gap_near, a.object_weight, a.lr) == (
            "models/sogmp_pp.pt", "sogmp++", True, 300, 2, "off-map", 0, 1e-4)
        assert _data_mix(a) == _data_mix(gen) and a.device == "cuda-dry" and a.precision == "bf16"
    assert probe.steps == 40 and probe.time_limit == 90 and gen.steps == 20 and gen.lr_final == 1e-5 and 0 < gen.time_limit < 570
    assert gen.export == str(out / "sogmp_pp_gpu.pt") and gen.out == str(work / "sogmp_pp_gpu.ckpt")   # _best stays
    assert (ft.init, _data_mix(ft), ft.ssim_weight, ft.lr) == (str(out / "sogmp_pp_gpu.pt"),
                                                              [("mines2", 2), ("sim_urg", 1)], 100, 2e-4)
    assert ft.export == str(out / "sogmp_pp_mines_gpu.pt") and 0 < ft.time_limit < 570
    for m in ("sogmp_pp_gpu", "sogmp_pp_mines_gpu"):
        r = parse("replay", f"replay_{m}.log")
        assert (r.bag, r.model, r.every, r.samples, r.horizon, r.pose_source) == (
            "data/real/mines_exp1.bag", str(out / f"{m}.pt"), 1, 8, 6, "auto")
    for k in range(4):
        e = parse("eval", f"eval_lobby_{k}.log")
        assert (e.model, e.shard, e.max_windows, e.samples, e.horizons, e.split, e.resume, e.engine) == (
            [str(out / "sogmp_pp_gpu.pt"), "last-frame"], f"{k}/4", 1000, 32, 10, "test", True, "torch")
    e = parse("eval", "eval_heldout.log")
    assert (Path(e.data).name, e.max_windows, e.samples) == ("heldout_indoor_rplidar", 48, 16)
    log = (out / "session.log").read_text()
    assert (out / "results.tar.gz").exists() and "probe: 0 windows/s -> 20 steps" in log   # no probe log: fallback
    assert "heldout48 rc 0;" in log and "lobby1000_shard3of4 rc 0;" in log     # each check's exit status
    # OBJ / GAP (session 37): session 35's terms reach the probe and the stage, not the fine-tune
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, capture_output=True, text=True, check=True,
                   env=env | {"WORK": str(tmp_path / "w3"), "OUT": str(out), "OBJ": "4", "GAP": "4"})
    for log_name in ("probe.log", "generic.log"):
        a = build_parser("train").parse_args(shlex.split((tmp_path / "w3" / log_name).read_text()))
        assert (a.object_weight, a.object_near, a.gap_weight, a.gap_near) == (4, "off-map", 4, "off-map")
    assert build_parser("train").parse_args(shlex.split((tmp_path / "w3" / "ft.log").read_text())).object_weight == 0
    # OBJ_NEAR (session 38): the narrower object set reaches the same two trainings
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, capture_output=True, text=True, check=True,
                   env=env | {"WORK": str(tmp_path / "w4"), "OUT": str(out), "OBJ": "4", "OBJ_NEAR": "off-map-free"})
    for log_name in ("probe.log", "generic.log"):
        a = build_parser("train").parse_args(shlex.split((tmp_path / "w4" / log_name).read_text()))
        assert (a.object_weight, a.object_near, a.ssim_spare_objects) == (4, "off-map-free", False)
    # SPARE (session 42): the spared SSIM term reaches the same two trainings, not the fine-tune
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, capture_output=True, text=True, check=True,
                   env=env | {"WORK": str(tmp_path / "w5"), "OUT": str(out), "OBJ": "4", "SPARE": "1", "MAP": "3"})
    for log_name in ("probe.log", "generic.log"):   # and MAP (session 43), with it
        a = build_parser("train").parse_args(shlex.split((tmp_path / "w5" / log_name).read_text()))
        assert a.ssim_spare_objects and a.map_weight == 3
    ft = build_parser("train").parse_args(shlex.split((tmp_path / "w5" / "ft.log").read_text()))
    assert not ft.ssim_spare_objects and ft.map_weight == 0 and gen.map_weight == 0
    # INIT, PUB, LEAN, TRAIN_ONLY (session 45): the publisher stage of the CPU script, from another model, reaches the
    # probe and the generic stage; the fine-tune starts from what it exported and trains the publisher alone
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, capture_output=True, text=True, check=True,
                   env=env | {"WORK": str(tmp_path / "w6"), "OUT": str(out), "INIT": "models/candidates/x.pt",
                              "PUB": "1", "LEAN": "16", "TRAIN_ONLY": "pub.", "MAP": "12"})
    for log_name in ("probe.log", "generic.log"):
        a = build_parser("train").parse_args(shlex.split((tmp_path / "w6" / log_name).read_text()))
        assert (a.init, a.publisher, a.lean, a.train_only, a.map_weight) == (
            "models/candidates/x.pt", True, 16, ["pub."], 12)
    ft = build_parser("train").parse_args(shlex.split((tmp_path / "w6" / "ft.log").read_text()))
    assert (ft.init, ft.lean, ft.train_only) == (str(out / "sogmp_pp_gpu.pt"), 0, ["pub."])
    assert (gen.publisher, gen.lean, gen.train_only) == (False, 0, None) and parse("train", "ft.log").train_only is None


def test_the_gpu_stages_data_phase_is_bounded_and_trains_on_what_was_made(tmp_path):
    """DATA_S: a dataset job still running at the deadline is stopped (rc 124), left out of the mix and of its
    check, and the run goes on to train and check on the rest."""
    work, out = tmp_path / "w", tmp_path / "o"
    out.mkdir()
    (out / "sogmp_pp_gpu.pt").write_bytes(b"")
    fake = tmp_path / "sogmp"                         # echoes, but the lobby and the skid-rover lobby hang
    fake.write_text('#!/bin/bash\ncase " $* " in *" sim --scenario lobby --seed 0 "*|*" --seed 222 "*) sleep 60 ;; esac\n'
                    'echo "$@"\n')
    fake.chmod(0o755)
    env = {**os.environ, "SOGMP": str(fake), "REMATCH": "echo", "WORK": str(work), "OUT": str(out), "DATA_S": "3",
           "DEVICE": "cuda-dry"}
    subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, env=env, capture_output=True, text=True,
                   check=True, timeout=50)                                      # not the 60 s of the hung jobs
    log = (out / "session.log").read_text()
    assert "lobby rc 124;" in log and "lobby_skid_sm rc 124;" in log and "office_skid_sm rc 0;" in log
    assert "left out (not made in time or failed): lobby lobby_skid_sm" in log
    gen = build_parser("train").parse_args(shlex.split((work / "generic.log").read_text()))
    names = [n for n, _ in _data_mix(gen)]
    assert names == ["office_legs", "lobby_dark", "outdoor_dark", "sim_urg", "office_skid_sm"]
    assert Path(gen.val).name == "office_legs"
    assert "heldout48 rc 0;" in log and "lobby1000" not in log.split("checked:")[1]    # no shards without a lobby
    # nothing made at all: it says so and stops, instead of checking the shipped model for the rest of the budget
    fake.write_text('#!/bin/bash\n[ "$1" = sim ] || [ "$1" = extract ] && exit 1\necho "$@"\n')
    env |= {"WORK": str(tmp_path / "w2"), "OUT": str(tmp_path / "o2")}
    p = subprocess.run(["bash", "deploy/gpu/train_sogmp_pp.sh"], cwd=REPO, env=env, capture_output=True, text=True,
                       timeout=50)
    log = (tmp_path / "o2" / "session.log").read_text()
    assert p.returncode == 1 and "no training data made: nothing to train" in log and "checked:" not in log


def test_the_stage_with_no_generic_steps_fine_tunes_the_shipped_model(tmp_path):
    """STEPS=0 (session 28): no generic stage and none of its evaluations; the mines_exp2 fine-tune starts from the
    shipped models/sogmp_pp.pt, as README's adapt-to-your-robot path does, and is replayed on mines_exp1."""
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(tmp_path / "o"), "STEPS": "0",
           "FT_SEED": "291", "REPLAY_POSES": "odometry"}
    p = subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=env, capture_output=True,
                       text=True, check=True)
    out = tmp_path / "o"
    assert not (out / "train.log").exists() and not (out / "eval_lobby.log").exists()
    assert "sim --scenario office --profile hokuyo-urg-04lx" in p.stdout and "extract data/real/mines_exp2.bag" in p.stdout
    assert "sim --scenario lobby" not in p.stdout                   # only the fine-tune's data is made
    argv = shlex.split((out / "ft.log").read_text())
    args = build_parser("train").parse_args(argv)
    assert (args.init, args.seed, args.steps, args.data) == (
        "models/sogmp_pp.pt", 291, 500, [str(tmp_path / "d" / "mines2"), str(tmp_path / "d" / "sim_urg")])
    argv = shlex.split((out / "replay.log").read_text())
    args = build_parser("replay").parse_args(argv)
    assert args.model == str(out / "sogmp_pp_mines.pt") and args.bag == "data/real/mines_exp1.bag"


def test_the_stage_with_nothing_to_train_says_so(tmp_path):
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(tmp_path / "o"), "STEPS": "0",
           "FT_STEPS": "0"}
    p = subprocess.run(["bash", "deploy/cpu/train_sogmp_pp_stage.sh"], cwd=REPO, env=env, capture_output=True, text=True)
    assert p.returncode == 2 and "nothing to train" in p.stderr and "sim --scenario" not in p.stdout


def test_the_sensor_matrix_scores_every_lidar_profile_in_the_unseen_world(tmp_path):
    """deploy/cpu/sensor_matrix.sh with SOGMP=echo: one test-only `indoor` set per named sensor profile (robots
    drawn per episode, a seed each) and one `sogmp eval` of the shipped model with the trivial predictors, on the
    set's only dataset where `sogmp sim` wrote a collection."""
    from sogmp_ros.sim.profiles import SENSORS
    done = tmp_path / "d" / "matrix_indoor_rplidar-a2"
    done.mkdir(parents=True)
    (done / "collection.json").write_text("{}")         # a set already made: reused, its dataset evaluated
    env = {**os.environ, "SOGMP": "echo", "D": str(tmp_path / "d"), "OUT": str(tmp_path / "o")}
    lines = subprocess.run(["bash", "deploy/cpu/sensor_matrix.sh"], cwd=REPO, env=env, capture_output=True,
                           text=True, check=True).stdout.splitlines()
    sims = [build_parser("sim").parse_args(shlex.split(x)) for x in lines if x.startswith("sim ")]
    evals = [build_parser("eval").parse_args(shlex.split(x)) for x in lines if x.startswith("eval ")]
    assert sorted(a.profile for a in sims) == sorted(set(SENSORS) - {"rplidar-a2"})
    assert {a.scenario for a in sims} == {"indoor"} and {a.robot for a in sims} == {"random"}
    assert len({a.seed for a in sims}) == len(sims) == 5
    assert len(evals) == len(SENSORS) == 6
    for e in evals:
        assert e.model == ["models/sogmp_pp.pt", "last-frame", "local-map", "last-or-map"]
        assert (e.max_windows, e.samples, e.horizons, e.split) == (48, 16, 10, "test")
    assert f"{done}/rplidar-a2" in [e.data for e in evals]
