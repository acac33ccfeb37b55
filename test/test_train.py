"""Training: loss goes down on a fixed batch, checkpoints resume exactly, DDP runs with gloo."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from sogmp_ros.cli.main import build_parser

from sogmp_ros.core.models import save_model
from sogmp_ros.data.dataset import write_dataset
from sogmp_ros.learn.train import Trainer, TrainConfig, make_batch


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from sogmp_ros.sim.runner import Simulation, stack_frames
    sim = Simulation("lobby", seed=3)
    chunks = []
    for e in range(3):
        sim.reset(episode=e, length=60)
        chunks.append(stack_frames(list(sim.frames(60))))
    a = {k: np.concatenate([c[k] for c in chunks]) for k in ("scans", "poses", "velocities", "stamps")}
    lid = sim.meta()["lidar"]
    meta = dict(sim.meta(), angle_min=lid["angle_min"], angle_increment=lid["angle_increment"],
                num_beams=lid["num_beams"], range_min=lid["range_min"], range_max=lid["range_max"],
                splits={"train": [0, 1], "val": [2], "test": []})
    path = tmp_path_factory.mktemp("data") / "tiny"
    write_dataset(path, a["scans"], a["poses"], a["velocities"], a["stamps"],
                  np.repeat(np.arange(3), 60).astype(np.int32), meta)
    return path


def cfg(data, out, **kw):
    base = dict(model_type="sogmp", data=[str(data)], out=str(out), batch_size=2, lr=1e-3, precision="fp32",
                device="cpu", val_every=0, ckpt_every=0, val_windows=4)
    base.update(kw)
    return TrainConfig(**base)


def test_batch_targets_are_the_next_scan_in_the_predicted_frame(tiny_dataset, tmp_path):
    tr = Trainer(cfg(tiny_dataset, tmp_path / "a.ckpt", model_type="sogmp++"), progress=False)
    grids, m, target = make_batch(tr.pred, tr.train, np.array([0, 5]))
    assert grids.shape == (2, 10, 64, 64) and m.shape == (2, 64, 64) and target.shape == (2, 64, 64)
    # the robot moves little in 0.1 s: most occupied target cells are occupied in the last observed grid
    # or next to one (static walls), none of this works if the frames were mixed up
    near = torch.nn.functional.max_pool2d(grids[:, -1:], 3, 1, 1)[:, 0]
    assert (target * near).sum() / target.sum() > 0.8


def test_loss_decreases_on_a_repeated_batch(tiny_dataset, tmp_path):
    tr = Trainer(cfg(tiny_dataset, tmp_path / "a.ckpt"), progress=False)
    idx = np.array([0, 7, 20, 33])
    first = tr.train_step(idx)["bce"]
    for _ in range(7):
        last = tr.train_step(idx)["bce"]
    assert last < 0.8 * first


def test_resume_is_exact(tiny_dataset, tmp_path):
    straight = Trainer(cfg(tiny_dataset, tmp_path / "s.ckpt", max_steps=4), progress=False)
    straight.fit()
    half = Trainer(cfg(tiny_dataset, tmp_path / "h.ckpt", max_steps=2), progress=False)
    half.fit()
    resumed = Trainer(cfg(tiny_dataset, tmp_path / "h.ckpt", max_steps=4), progress=False)
    resumed.load(tmp_path / "h.ckpt")
    assert resumed.step == 2
    resumed.fit()
    for (k, a), (_, b) in zip(straight.model.state_dict().items(), resumed.model.state_dict().items()):
        assert torch.equal(a, b), k
    assert straight.step == resumed.step == 4


def test_resume_rejects_other_model_type(tiny_dataset, tmp_path):
    t = Trainer(cfg(tiny_dataset, tmp_path / "x.ckpt", max_steps=1), progress=False)
    t.fit()
    other = Trainer(cfg(tiny_dataset, tmp_path / "x.ckpt", model_type="sogmp++"), progress=False)
    with pytest.raises(ValueError, match="'sogmp' model"):
        other.load(tmp_path / "x.ckpt")


def test_ddp_two_processes_gloo(tiny_dataset, tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "sogmp_ros.cli.main", "train", "--data", str(tiny_dataset), "--model", "sogmp",
           "--out", str(tmp_path / "ddp.ckpt"), "--steps", "2", "--batch-size", "4", "--precision", "fp32",
           "--device", "cpu", "--val-every", "0", "--no-progress", "--export", str(tmp_path / "ddp.pt")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    ck = torch.load(tmp_path / "ddp.ckpt", weights_only=False)
    assert ck["step"] == 2
    assert (tmp_path / "ddp.pt").exists() and (tmp_path / "ddp.json").exists()


def test_lr_schedule_constant_then_cosine_and_applied_on_resume(tiny_dataset, tmp_path):
    t = Trainer(cfg(tiny_dataset, tmp_path / "lr.ckpt", max_steps=10, lr=1e-3, lr_final=1e-4, decay_start=4),
                progress=False)
    lrs = [t.lr_at(s) for s in range(11)]
    assert lrs[:5] == [1e-3] * 5                                  # constant until decay_start (step 4 = start)
    assert lrs[7] == pytest.approx(1e-4 + 0.5 * 9e-4 * (1 + math.cos(math.pi * 3 / 6)))   # = 5.5e-4 midway
    assert lrs[10] == pytest.approx(1e-4) and all(a >= b for a, b in zip(lrs, lrs[1:]))
    # a model trained at constant lr, resumed with a decay: the optimizer follows the new schedule,
    # not the lr its checkpoint restored
    const = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", max_steps=6, lr=1e-3), progress=False)
    const.fit()
    again = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", max_steps=8, lr=1e-3, lr_final=2e-4, decay_start=6),
                    progress=False)
    again.load(tmp_path / "c.ckpt")
    out = again.train_step(again.permutation(0)[again.pos:again.pos + 2])
    assert out["lr"] == pytest.approx(1e-3) and again.opt.param_groups[0]["lr"] == pytest.approx(1e-3)
    again.step = 7
    assert again.train_step(again.permutation(0)[:2])["lr"] == pytest.approx(2e-4 + 0.5 * 8e-4 * (1 + math.cos(math.pi / 2)))


def test_init_warm_starts_from_a_shipped_model_and_rejects_another_type(tiny_dataset, tmp_path):
    from sogmp_ros.core.models import ModelLoadError, load_model
    first = Trainer(cfg(tiny_dataset, tmp_path / "f.ckpt", max_steps=3), progress=False)
    first.fit()
    first.export(tmp_path / "f.pt")
    shipped, _ = load_model(tmp_path / "f.pt")                       # fp16 round trip of first's weights
    warm = Trainer(cfg(tiny_dataset, tmp_path / "w.ckpt", init=str(tmp_path / "f.pt"), seed=1), progress=False)
    assert warm.step == 0 and not warm.opt.state                      # weights only: fresh optimizer
    for (k, a), (_, b) in zip(warm.model.state_dict().items(), shipped.state_dict().items()):
        assert torch.equal(a, b), k
    cold = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", seed=1), progress=False)   # same seed, no init
    assert not torch.equal(next(cold.model.parameters()), next(warm.model.parameters()))
    warm.cfg.max_steps = 1
    warm.fit()
    card = load_model(warm.export(tmp_path / "w.pt"))[1]
    assert card["init"]["path"] == str(tmp_path / "f.pt") and card["init"]["training"]["steps"] == 3
    assert card["training"]["steps"] == 1 and card["total_steps"] == 4       # 3 before the warm start + 1
    # the card names where the data came from: sim seed 3; the writer splits the fixture's 3 episodes of
    # 60 frames by the paper's fractions, one episode to each split, so train = 1 episode, 60 frames
    src = card["training"]["data"][0]
    assert (src["scenario"], src["seed"], src["split"], src["episodes"], src["split_frames"]) == ("lobby", 3, "train", 1, 60)
    with pytest.raises(ModelLoadError, match="model type is 'sogmp'"):
        Trainer(cfg(tiny_dataset, tmp_path / "pp.ckpt", model_type="sogmp++", init=str(tmp_path / "f.pt")),
                progress=False)


def test_init_adds_a_zero_skip_head_to_a_model_without_one(tiny_dataset, tmp_path):
    """--skip with --init of a model without the head: its weights are taken, the head starts at zero
    (same predictions as the source), and training moves the head."""
    from sogmp_ros.core.models import load_model
    first = Trainer(cfg(tiny_dataset, tmp_path / "f.ckpt", max_steps=2), progress=False)
    first.fit()
    first.export(tmp_path / "f.pt")
    src, _ = load_model(tmp_path / "f.pt")
    warm = Trainer(cfg(tiny_dataset, tmp_path / "s.ckpt", init=str(tmp_path / "f.pt"), skip=True, max_steps=3),
                   progress=False)
    assert warm.model.cfg.skip and not warm.model.skip.net[-1].weight.any()
    for k, v in src.state_dict().items():
        assert torch.equal(warm.model.state_dict()[k], v), k
    warm.fit()
    assert warm.model.skip.net[-1].weight.abs().sum() > 0
    assert load_model(warm.export(tmp_path / "s.pt"))[0].cfg.skip
    again = Trainer(cfg(tiny_dataset, tmp_path / "x.ckpt", init=str(tmp_path / "s.pt")), progress=False)
    assert again.model.cfg.skip                                          # --init of a skip model keeps the head
    assert torch.equal(again.model.skip.net[-1].weight, load_model(tmp_path / "s.pt")[0].skip.net[-1].weight)


def train_repeated_batch(data, out, idx=(0, 7, 20, 33), **kw):
    """12 steps on one fixed batch of 4 windows -> (last step's parts, mean map of the batch at z = 0, targets)."""
    idx = np.array(idx)
    torch.manual_seed(0)
    tr = Trainer(cfg(data, out, lr=2e-3, **kw), progress=False)
    for _ in range(12):
        parts = tr.train_step(idx)
    grids, m, target = make_batch(tr.pred, tr.train, idx)
    with torch.no_grad():
        prob = tr.model(grids, m, eps=torch.zeros((4, 2, 16, 16)))[0]
    return parts, prob, target


def test_ssim_term_is_added_and_sharpens_a_repeated_batch(tiny_dataset, tmp_path):
    from sogmp_ros.core.metrics import ssim

    def run(weight):
        parts, prob, target = train_repeated_batch(tiny_dataset, tmp_path / f"w{weight}.ckpt", ssim_weight=weight)
        return parts, float(ssim(prob, target).mean())

    plain, s_plain = run(0.0)
    sharp, s_sharp = run(200.0)
    assert "dssim" not in plain and 0.0 < sharp["dssim"] < 1.0
    assert sharp["loss"] == pytest.approx(sharp["bce"] + 0.01 * sharp["kl"] + 200.0 * sharp["dssim"], rel=1e-4)
    assert s_sharp > s_plain                                  # the term does what it is for


def test_gap_term_is_added_and_clears_the_cells_between_objects(tiny_dataset, tmp_path):
    from sogmp_ros.core.metrics import gap_cells

    def run(weight):
        parts, prob, target = train_repeated_batch(tiny_dataset, tmp_path / f"g{weight}.ckpt", gap_weight=weight)
        gap = gap_cells(target)
        return parts, float(prob[gap].mean()), int(gap.sum())

    plain, p_plain, n_gap = run(0.0)
    cleared, p_cleared, _ = run(20.0)
    assert n_gap > 0                                          # the lobby's targets have gap cells to clear
    assert "gap_bce" not in plain and cleared["gap_bce"] > 0
    assert cleared["loss"] == pytest.approx(cleared["bce"] + 0.01 * cleared["kl"] + 20.0 * cleared["gap_bce"], rel=1e-4)
    assert p_cleared < p_plain                                # the term does what it is for
    with pytest.raises(ValueError, match="--gap-weight must be a finite number >= 0"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", gap_weight=-1.0), progress=False)


def test_off_map_gap_term_weighs_only_the_gaps_next_to_cells_the_map_lacks(tiny_dataset, tmp_path):
    import math
    from sogmp_ros.core.metrics import gap_cells, off_map_cells
    from sogmp_ros.learn.train import gap_bce
    tr = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", model_type="sogmp++"), progress=False)
    idx = np.array([0, 7, 20, 33])
    _, m, target = make_batch(tr.pred, tr.train, idx)
    every, near = gap_cells(target), gap_cells(target, near=off_map_cells(target, m))
    assert 0 < int(near.sum()) < int(every.sum())             # the lobby has both kinds of gap
    zero = torch.zeros_like(target)                           # p = 0.5 everywhere: BCE(p, 0) = log 2 per cell
    assert float(gap_bce(zero, target)) == pytest.approx(math.log(2) * int(every.sum()) / 4, rel=1e-6)
    assert float(gap_bce(zero, target, m)) == pytest.approx(math.log(2) * int(near.sum()) / 4, rel=1e-6)

    def run(near_kind):
        parts, prob, tgt = train_repeated_batch(tiny_dataset, tmp_path / f"n{near_kind}.ckpt", model_type="sogmp++",
                                                gap_weight=20.0, gap_near=near_kind)
        return parts, float(prob[every & ~near].mean())

    _, mapped_all = run("all")
    parts, mapped_off = run("off-map")
    assert parts["gap_bce"] > 0
    assert mapped_off > mapped_all                            # the gaps between mapped cells are left alone
    with pytest.raises(ValueError, match="--gap-near off-map reads the local static map m"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", gap_weight=1.0, gap_near="off-map"), progress=False)
    with pytest.raises(ValueError, match="--gap-near must be"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", model_type="sogmp++", gap_near="people"), progress=False)


def test_object_term_is_added_and_raises_the_small_objects(tiny_dataset, tmp_path):
    import math
    from sogmp_ros.core.metrics import off_map_cells, small_object_cells
    from sogmp_ros.learn.train import object_bce

    tr = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", model_type="sogmp++"), progress=False)
    _, m, target = make_batch(tr.pred, tr.train, np.array([0, 7, 20, 33]))     # train_repeated_batch's windows
    every = small_object_cells(target)
    off = small_object_cells(target, near=off_map_cells(target, m))
    assert 0 < int(off.sum()) < int(every.sum())              # legs to find, and small objects that m holds

    def run(weight, near="all"):
        parts, prob, _ = train_repeated_batch(tiny_dataset, tmp_path / f"b{weight}{near}.ckpt",
                                              model_type="sogmp++", object_weight=weight, object_near=near)
        return parts, float(prob[every].mean()), float(prob[every & ~off].mean())

    plain, p_plain, _ = run(0.0)
    raised, p_raised, mapped_all = run(20.0)
    assert "object_bce" not in plain and raised["object_bce"] > 0
    assert raised["loss"] == pytest.approx(raised["bce"] + 0.01 * raised["kl"] + 20.0 * raised["object_bce"],
                                           rel=1e-4)
    assert p_raised > p_plain                                 # the term does what it is for
    off_parts, _, mapped_off = run(20.0, "off-map")
    assert off_parts["object_bce"] > 0
    assert mapped_off < mapped_all                            # off-map: the small objects m holds are not weighed
    # the sum is over the small objects' cells (off-map: only those m lacks), BCE(p, 1) = log 2 at p = 0.5
    zero = torch.zeros_like(target)
    assert float(object_bce(zero, target)) == pytest.approx(math.log(2) * int(every.sum()) / 4, rel=1e-6)
    assert float(object_bce(zero, target, m)) == pytest.approx(math.log(2) * int(off.sum()) / 4, rel=1e-6)
    assert float(object_bce(torch.full_like(target, 30.0), target)) < 1e-6        # p = 1 there: no loss
    with pytest.raises(ValueError, match="--object-weight must be a finite number >= 0"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", object_weight=float("nan")), progress=False)
    with pytest.raises(ValueError, match="--object-near off-map reads the local static map m"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", object_weight=1.0, object_near="off-map"), progress=False)
    with pytest.raises(ValueError, match="--object-near must be"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", model_type="sogmp++", object_near="legs"), progress=False)


def test_object_term_off_map_free_leaves_the_objects_on_floor_not_seen_free(tiny_dataset, tmp_path):
    import math
    from sogmp_ros.core.metrics import off_map_cells, small_object_cells
    from sogmp_ros.learn.train import object_bce

    idx = (1, 11, 26, 35)                                     # windows of the tiny lobby with both kinds
    tr = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", model_type="sogmp++"), progress=False)
    _, m, target, free = make_batch(tr.pred, tr.train, np.array(idx), with_free=True)
    assert free.dtype == torch.bool and free.shape == target.shape
    off = small_object_cells(target, near=off_map_cells(target, m))
    unseen = off & ~free                                      # off the map, on cells the inputs did not see free
    assert 0 < int(unseen.sum()) < int(off.sum())
    zero = torch.zeros_like(target)                           # BCE(p, 1) = log 2 per weighed cell at p = 0.5
    assert float(object_bce(zero, target, m, free)) == pytest.approx(math.log(2) * int((off & free).sum()) / 4,
                                                                   rel=1e-6)

    def run(near):
        parts, prob, _ = train_repeated_batch(tiny_dataset, tmp_path / f"f{near}.ckpt", idx=idx, model_type="sogmp++",
                                              object_weight=20.0, object_near=near)
        return parts, float(prob[unseen].mean())

    parts_off, unseen_off = run("off-map")
    parts_free, unseen_free = run("off-map-free")
    assert 0 < parts_free["object_bce"] < parts_off["object_bce"]
    assert unseen_free < unseen_off                           # those are left alone
    with pytest.raises(ValueError, match="--object-near off-map-free reads the local static map m"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", object_weight=1.0, object_near="off-map-free"),
                progress=False)


def test_spared_windows_and_the_spared_ssim_term_by_hand():
    from sogmp_ros.core.metrics import ssim, ssim_map
    from sogmp_ros.learn.train import dissimilarity, spared_windows
    cells = torch.zeros(2, 64, 64, dtype=torch.bool)
    cells[0, 32, 40] = True                                   # windows a in 22..32, b in 30..40 hold it
    cells[1, 0, 0] = True                                     # only the window at (0, 0) holds a corner cell
    sp = spared_windows(cells)
    assert sp.shape == (2, 54, 54) and int(sp[0].sum()) == 121 and int(sp[1].sum()) == 1
    assert bool(sp[0, 22:33, 30:41].all()) and not bool(sp[0, 21, 30]) and not bool(sp[0, 22, 41]) and bool(sp[1, 0, 0])
    g = torch.Generator().manual_seed(0)
    logits, target = torch.randn(2, 64, 64, generator=g), (torch.rand(2, 64, 64, generator=g) > 0.9).float()
    s = ssim_map(torch.sigmoid(logits), target)
    assert torch.allclose(s.mean((-2, -1)), ssim(torch.sigmoid(logits), target))
    assert float(dissimilarity(logits, target)) == pytest.approx(float((1 - ssim(torch.sigmoid(logits), target)).mean()),
                                                                 rel=1e-6)
    want = 0.5 * (float((1 - s[0])[~sp[0]].mean()) + float((1 - s[1])[~sp[1]].mean()))
    assert float(dissimilarity(logits, target, sp)) == pytest.approx(want, rel=1e-6)
    # the object's own cell (32, 40) lies in the spared windows only: the spared term does not see it, the plain does
    moved = logits.clone()
    moved[0, 32, 40] += 5.0
    assert float(dissimilarity(moved, target, sp)) == pytest.approx(float(dissimilarity(logits, target, sp)), rel=1e-7)
    assert float(dissimilarity(moved, target)) != pytest.approx(float(dissimilarity(logits, target)), rel=1e-7)
    every = torch.ones(1, 54, 54, dtype=torch.bool)           # a map with every position spared adds 0
    assert float(dissimilarity(logits[:1], target[:1], every)) == 0.0


def test_map_term_by_hand_raises_the_mapped_cells_only_and_is_recorded(tiny_dataset, tmp_path):
    import math
    from sogmp_ros.core.models import load_model
    from sogmp_ros.learn.train import map_bce, on_map_cells
    # by hand: 3 occupied target cells, m holds 2 of them and one free cell; the term sums BCE(p, 1) over those 2
    target, m = torch.zeros(1, 4, 4), torch.zeros(1, 4, 4)
    target[0, 0, 0] = target[0, 1, 2] = target[0, 3, 3] = 1.0
    m[0, 0, 0] = m[0, 1, 2] = m[0, 2, 2] = 1.0
    cells = on_map_cells(target, m)
    assert torch.nonzero(cells[0]).tolist() == [[0, 0], [1, 2]]
    logits = torch.zeros(1, 4, 4)
    logits[0, 0, 0] = 30.0                                    # p = 1 there: no loss; (1, 2) at p = 0.5: log 2
    assert float(map_bce(logits, target, m)) == pytest.approx(math.log(2), rel=1e-6)
    # in training: the term is added with its weight, raises the mapped cells and leaves the others as they were
    tr = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", model_type="sogmp++"), progress=False)
    _, m, target = make_batch(tr.pred, tr.train, np.array([0, 7, 20, 33]))     # train_repeated_batch's windows
    on = on_map_cells(target, m)
    assert 0 < int(on.sum()) < int((target >= 0.5).sum())     # mapped walls, and occupied cells that m lacks
    plain, p_plain, _ = train_repeated_batch(tiny_dataset, tmp_path / "m0.ckpt", model_type="sogmp++")
    leaned, p_leaned, _ = train_repeated_batch(tiny_dataset, tmp_path / "m20.ckpt", model_type="sogmp++",
                                               map_weight=20.0)
    assert "map_bce" not in plain and leaned["map_bce"] > 0
    assert leaned["loss"] == pytest.approx(leaned["bce"] + 0.01 * leaned["kl"] + 20.0 * leaned["map_bce"], rel=1e-4)
    assert float(p_leaned[on].mean()) > float(p_plain[on].mean())
    tr = Trainer(cfg(tiny_dataset, tmp_path / "mc.ckpt", model_type="sogmp++", map_weight=3.0), progress=False)
    assert load_model(tr.export(tmp_path / "mc.pt"))[1]["training"]["map_weight"] == 3.0
    with pytest.raises(ValueError, match="--map-weight weighs the cells the local static map m holds"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", map_weight=1.0), progress=False)
    with pytest.raises(ValueError, match="--map-weight must be a finite number >= 0"):
        Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", model_type="sogmp++", map_weight=-1.0), progress=False)


def test_ssim_spare_objects_trains_and_is_recorded_and_refused_without_both_terms(tiny_dataset, tmp_path):
    from sogmp_ros.core.models import load_model
    from sogmp_ros.learn.train import dissimilarity, object_cells, spared_windows
    idx = np.array([0, 7, 20, 33])
    kw = dict(model_type="sogmp++", object_weight=20.0, object_near="off-map", ssim_weight=200.0)
    torch.manual_seed(0)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "s.ckpt", ssim_spare_objects=True, **kw), progress=False)
    _, m, target = make_batch(tr.pred, tr.train, idx)
    cells = object_cells(target, m)
    assert int(cells.sum()) > 0                               # the lobby's batch has small off-map objects to spare
    # the first step's SSIM term is the spared one: recompute it from the same weights and noise
    state = torch.get_rng_state()
    grids = make_batch(tr.pred, tr.train, idx)[0]
    with torch.no_grad():
        tr.net.train()
        logits = tr.net(grids, m, return_logits=True)[0]
    torch.set_rng_state(state)
    parts = tr.train_step(idx)
    want = float(dissimilarity(logits, target, spared_windows(cells)))
    assert parts["dssim"] == pytest.approx(want, rel=1e-4)
    assert parts["dssim"] != pytest.approx(float(dissimilarity(logits, target)), rel=1e-4)
    _, card = load_model(tr.export(tmp_path / "s.pt"))
    assert card["training"]["ssim_spare_objects"] is True
    for bad in ({"ssim_weight": 0.0}, {"object_weight": 0.0}):
        with pytest.raises(ValueError, match="--ssim-spare-objects .* needs --ssim-weight > 0 and --object-weight > 0"):
            Trainer(cfg(tiny_dataset, tmp_path / "bad.ckpt", ssim_spare_objects=True, **(kw | bad)), progress=False)


def skip_source(tmp_path):
    """A saved random SOGMP++ with the skip head (its last layer non-zero), to warm-start from."""
    from test_pipeline import sharp_model
    src = tmp_path / "skip.pt"
    save_model(src, sharp_model("sogmp+++skip").eval(), {})
    return src


def same_as_source(tr, src):
    """Checks that the warm-started ``tr.model`` predicts on two windows what the model saved at ``src`` does ->
    (grids, m, eps, that model), for the checks that follow."""
    from sogmp_ros.core.models import load_model
    grids, m, _ = make_batch(tr.pred, tr.train, np.array([0, 9]))
    eps = torch.randn((2, 2, 16, 16), generator=torch.Generator().manual_seed(0))
    base = load_model(src)[0]
    tr.model.eval()
    with torch.no_grad():
        torch.testing.assert_close(tr.model(grids, m, eps=eps)[0], base(grids, m, eps=eps)[0])
    return grids, m, eps, base


def test_skip_last_warm_start_from_a_skip_model_predicts_the_same(tiny_dataset, tmp_path):
    src = skip_source(tmp_path)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "l.ckpt", model_type="sogmp++", init=str(src), skip_last=True),
                 progress=False)
    assert tr.model.cfg.skip and tr.model.cfg.skip_last
    assert tr.model.skip.net[0].weight.shape[1] == 34 and not tr.model.skip.net[0].weight[:, 33].any()
    grids, m, eps, base = same_as_source(tr, src)
    with torch.no_grad():
        tr.model.skip.net[0].weight[:, 33] = 1.0                 # now the newest frame matters
        assert (tr.model(grids, m, eps=eps)[0] - base(grids, m, eps=eps)[0]).abs().max() > 1e-3
    # a later --init of the skip_last model keeps it without the flag
    path = tr.export(tmp_path / "last.pt")
    assert Trainer(cfg(tiny_dataset, tmp_path / "k.ckpt", model_type="sogmp++", init=str(path)),
                   progress=False).model.cfg.skip_last


def test_skip_context_warm_start_predicts_the_same_and_the_branch_sees_15_cells(tiny_dataset, tmp_path):
    from sogmp_ros.core.models import load_model
    src = skip_source(tmp_path)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", model_type="sogmp++", init=str(src), skip_context=8),
                 progress=False)
    ctx = tr.model.skip.context
    assert tr.model.cfg.skip and tr.model.cfg.skip_context == 8 and not tr.model.cfg.skip_last
    # 33 -> 8 (3x3), 8 -> 8 (3x3, dilation 2), 8 -> 8 (3x3, dilation 4), 8 -> 1 (1x1), with biases
    assert sum(p.numel() for p in ctx.parameters()) == (33 * 9 + 1) * 8 + 2 * (8 * 9 + 1) * 8 + 8 + 1 == 3561
    grids, m, eps, base = same_as_source(tr, src)
    with torch.no_grad():
        # the branch's view: a change at one cell reaches the cells at most 7 away (1 + 2 + 4), no further
        for layer in ctx:
            if isinstance(layer, torch.nn.Conv2d):
                layer.weight.fill_(0.1)
                layer.bias.zero_()
        x = torch.zeros(1, 33, 64, 64)
        x2 = x.clone()
        x2[0, :, 30, 30] = 1.0
        d = (ctx(x2) - ctx(x))[0, 0].abs() > 0
        rows, cols = torch.nonzero(d, as_tuple=True)
        assert (int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())) == (23, 37, 23, 37)
        assert (tr.model(grids, m, eps=eps)[0] - base(grids, m, eps=eps)[0]).abs().max() > 1e-3   # and it is added
    # the exported model keeps the branch (a later --init without the flag too), and a wrong width is refused
    path = tr.export(tmp_path / "ctx.pt")
    assert load_model(path)[0].cfg.skip_context == 8
    assert Trainer(cfg(tiny_dataset, tmp_path / "k.ckpt", model_type="sogmp++", init=str(path)),
                   progress=False).model.cfg.skip_context == 8
    with pytest.raises(ValueError, match="differs from the one trained here"):
        Trainer(cfg(tiny_dataset, tmp_path / "w.ckpt", model_type="sogmp++", init=str(path), skip_context=16),
                progress=False)


def test_head_gains_lets_the_skip_head_only_gain_parts():
    from dataclasses import replace
    from sogmp_ros.core.models.sogmp import ModelConfig
    from sogmp_ros.learn.train import head_gains
    plain = ModelConfig(model_type="sogmp++")
    skip = replace(plain, skip=True)
    last, ctx = replace(skip, skip_last=True), replace(skip, skip_context=8)
    both = replace(last, skip_context=8)
    assert head_gains(skip, skip) == set() and head_gains(plain, plain) == set()
    assert head_gains(plain, skip) == head_gains(plain, both) == {"skip"}      # a whole new head, with its parts
    assert head_gains(skip, last) == {"skip_last"} and head_gains(skip, ctx) == {"skip_context"}
    assert head_gains(skip, both) == {"skip_last", "skip_context"}
    assert head_gains(ctx, both) == {"skip_last"} and head_gains(last, both) == {"skip_context"}
    # a part lost or changed, or anything outside the head changed, is not a gain
    for src, mine in ((skip, plain), (last, skip), (last, ctx), (both, last), (ctx, replace(skip, skip_context=16)),
                      (skip, replace(skip, skip_channels=8)), (skip, replace(last, hidden=16)),
                      (plain, replace(skip, hidden=16))):
        assert head_gains(src, mine) is None, (src, mine)


def test_head_gains_a_lean_head_and_a_publisher_only_as_new_parts():
    from dataclasses import replace
    from sogmp_ros.core.models.sogmp import ModelConfig
    from sogmp_ros.learn.train import head_gains
    skip = ModelConfig(model_type="sogmp++", skip=True)
    lean = replace(skip, lean=16)
    assert head_gains(skip, lean) == {"lean"} and head_gains(lean, lean) == set()
    assert head_gains(ModelConfig(model_type="sogmp++"), lean) == {"skip", "lean"}
    assert head_gains(skip, replace(lean, skip_context=8)) == {"lean", "skip_context"}
    assert head_gains(lean, skip) is None and head_gains(lean, replace(skip, lean=8)) is None
    pub = replace(skip, publisher=True)
    assert head_gains(skip, pub) == {"publisher"} and head_gains(skip, replace(pub, lean=16)) == {"publisher", "lean"}
    assert head_gains(pub, pub) == set() and head_gains(pub, skip) is None
    assert head_gains(skip, replace(pub, skip_last=True)) is None          # the copy cannot gain a part at once


def test_lean_head_warm_start_trains_alone_and_leans_the_mapped_cells(tiny_dataset, tmp_path):
    """--lean 8 --train-only lean. on a saved model: the same predictions at first, only lean.* moves, the map term
    raises the published mapped cells, the card and config record it; rollout training is refused with it."""
    from sogmp_ros.core.models import load_model
    from sogmp_ros.learn.train import on_map_cells
    src = skip_source(tmp_path)
    kw = dict(model_type="sogmp++", init=str(src), lean=8, train_only=("lean.",), lr=2e-3, map_weight=20.0)
    torch.manual_seed(0)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "l.ckpt", **kw), progress=False)
    assert tr.model.cfg.lean == 8 and tr.model.lean.net[0].weight.shape[1] == 34     # cat[h, m, newest frame]
    grids, m, eps, base = same_as_source(tr, src)
    before = {n: q.detach().clone() for n, q in tr.model.named_parameters()}
    idx = np.array([0, 7, 20, 33])
    for _ in range(12):
        parts = tr.train_step(idx)
    moved = {n for n, q in tr.model.named_parameters() if not torch.equal(q, before[n])}
    assert moved and all(n.startswith("lean.") for n in moved) and parts["map_bce"] > 0
    grids, m, target = make_batch(tr.pred, tr.train, idx)
    on = on_map_cells(target, m)
    tr.model.eval()
    z = torch.zeros((4, 2, 16, 16))
    with torch.no_grad():
        leaned, plain = tr.model(grids, m, eps=z)[0], base(grids, m, eps=z)[0]
    assert float(leaned[on].mean()) > float(plain[on].mean()) + 0.02
    model, card = load_model(tr.export(tmp_path / "l.pt"))
    assert model.cfg.lean == 8 and card["training"]["train_only"] == ["lean."]
    assert Trainer(cfg(tiny_dataset, tmp_path / "k.ckpt", model_type="sogmp++", init=str(tmp_path / "l.pt")),
                   progress=False).model.cfg.lean == 8                               # a warm start keeps the head
    with pytest.raises(ValueError, match="would feed back the published"):
        Trainer(cfg(tiny_dataset, tmp_path / "r.ckpt", model_type="sogmp++", lean=8, rollout_steps=2), progress=False)
    with pytest.raises(ValueError, match="--lean / --publisher are SOGMP heads"):
        Trainer(cfg(tiny_dataset, tmp_path / "b.ckpt", model_type="convlstm", lean=8), progress=False)


def test_publisher_warm_start_copies_the_vae_trains_alone_and_leans_the_mapped_cells(tiny_dataset, tmp_path):
    """--publisher --train-only pub. on a saved model: pub starts as a copy of its VAE (the same predictions), only
    pub.* moves (the first VAE, which is fed back, stays), and the map term raises the published mapped cells above
    what the same training without it publishes."""
    from sogmp_ros.core.models import load_model
    from sogmp_ros.learn.train import on_map_cells
    src = skip_source(tmp_path)
    idx, z, published = np.array([0, 7, 20, 33]), torch.zeros((4, 2, 16, 16)), {}
    for w in (0.0, 20.0):
        torch.manual_seed(0)
        tr = Trainer(cfg(tiny_dataset, tmp_path / f"p{w:g}.ckpt", model_type="sogmp++", init=str(src), publisher=True,
                         train_only=("pub.",), lr=3e-4, map_weight=w), progress=False)
        assert torch.equal(tr.model.pub.decoder.up[-1].weight, tr.model.decoder.up[-1].weight)
        same_as_source(tr, src)
        before = {n: q.detach().clone() for n, q in tr.model.named_parameters()}
        for _ in range(12):
            tr.train_step(idx)
        moved = {n for n, q in tr.model.named_parameters() if not torch.equal(q, before[n])}
        assert moved and all(n.startswith("pub.") for n in moved) and any(n.startswith("pub.encoder.") for n in moved)
        grids, m, target = make_batch(tr.pred, tr.train, idx)
        tr.model.eval()
        with torch.no_grad():
            published[w] = tr.model(grids, m, eps=z)[0]
    on = on_map_cells(target, m)
    assert float(published[20.0][on].mean()) > float(published[0.0][on].mean()) + 0.02
    model, _ = load_model(tr.export(tmp_path / "p.pt"))
    assert model.cfg.publisher and model.feeds_apart
    for only in ((), ("pub.", "encoder.")):    # the fed-back VAE would get no gradient: refused, with the flag's name
        with pytest.raises(ValueError, match="--train-only pub."):
            Trainer(cfg(tiny_dataset, tmp_path / "r.ckpt", model_type="sogmp++", init=str(tmp_path / "p.pt"),
                        train_only=only), progress=False)
    with pytest.raises(ValueError, match="differs from the one trained here"):     # a copy and a new head at once
        Trainer(cfg(tiny_dataset, tmp_path / "q.ckpt", model_type="sogmp++", init=str(src), publisher=True,
                    skip_context=8), progress=False)


def test_warm_start_adding_skip_last_and_the_context_branch_at_once_predicts_the_same(tiny_dataset, tmp_path):
    src = skip_source(tmp_path)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "lc.ckpt", model_type="sogmp++", init=str(src), skip_last=True,
                     skip_context=8), progress=False)
    assert tr.model.cfg.skip_last and tr.model.cfg.skip_context == 8
    # both read cat[h, m, newest frame]: 34 channels; the head's new channel and the branch's last layer start at 0
    assert tr.model.skip.net[0].weight.shape[1] == 34 and tr.model.skip.context[0].weight.shape[1] == 34
    assert not tr.model.skip.net[0].weight[:, 33].any() and not tr.model.skip.context[-1].weight.any()
    grids, m, eps, base = same_as_source(tr, src)
    with torch.no_grad():
        tr.model.skip.context[-1].bias.fill_(0.5)                # the branch is added once it is non-zero
        assert (tr.model(grids, m, eps=eps)[0] - base(grids, m, eps=eps)[0]).abs().max() > 1e-3


def test_skip_last_warm_start_from_a_model_with_the_context_branch_predicts_the_same(tiny_dataset, tmp_path):
    from test_pipeline import sharp_model
    src = tmp_path / "ctx.pt"
    save_model(src, sharp_model("sogmp+++skip+ctx").eval(), {})    # both branches non-zero, 33 input channels
    tr = Trainer(cfg(tiny_dataset, tmp_path / "cl.ckpt", model_type="sogmp++", init=str(src), skip_last=True),
                 progress=False)
    assert tr.model.cfg.skip_last and tr.model.cfg.skip_context == 8
    # both branches read the newest frame now, through a new zero-weight input channel each
    for first in (tr.model.skip.net[0], tr.model.skip.context[0]):
        assert first.weight.shape[1] == 34 and not first.weight[:, 33].any()
    same_as_source(tr, src)


def test_train_only_moves_the_named_parameters_and_nothing_else(tiny_dataset, tmp_path):
    from sogmp_ros.core.models import load_model
    src = skip_source(tmp_path)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", model_type="sogmp++", init=str(src), skip_context=8,
                     train_only=("skip.context.",)), progress=False)
    before = {n: q.detach().clone() for n, q in tr.model.named_parameters()}
    buffers = {n: b.detach().clone() for n, b in tr.model.named_buffers() if b.is_floating_point()}
    for _ in range(3):
        tr.train_step(np.array([0, 9]))
    moved = {n for n, q in tr.model.named_parameters() if not torch.equal(q, before[n])}
    assert moved and all(n.startswith("skip.context.") for n in moved)
    assert "skip.context.6.weight" in moved                    # the zero last layer learns first
    assert len(tr.opt.param_groups[0]["params"]) == 8          # 4 convs' weights and biases
    # the frozen network's BatchNorm statistics stay as the warm start had them (its layers run in eval mode)
    assert len(tr.frozen_norms) == 12 and buffers
    assert all(torch.equal(b, buffers[n]) for n, b in tr.model.named_buffers() if n in buffers)
    assert Trainer(cfg(tiny_dataset, tmp_path / "all.ckpt", model_type="sogmp++"), progress=False).frozen_norms == []
    _, card = load_model(tr.export(tmp_path / "o.pt"))
    assert card["training"]["train_only"] == ["skip.context."]
    with pytest.raises(ValueError, match="--train-only 'decoder.nope': no parameter"):
        Trainer(cfg(tiny_dataset, tmp_path / "b.ckpt", model_type="sogmp++", init=str(src),
                    train_only=("decoder.nope",)), progress=False)


def test_time_limit_stops_at_a_step_boundary_checkpoints_and_the_card_says_so(tiny_dataset, tmp_path):
    from sogmp_ros.core.models import load_model
    tr = Trainer(cfg(tiny_dataset, tmp_path / "t.ckpt", max_steps=10, time_limit=1e-6, val_every=5), progress=False)
    tr.fit()
    assert tr.step == 1                                   # the first step already took longer than the limit
    assert tr.stopped_early == {"reason": "time limit 1e-06 s", "at_step": 1, "of_steps": 10}
    assert [h["step"] for h in tr.history if h["kind"] == "val"] == [1]   # validated at the stop
    _, card = load_model(tr.export(tmp_path / "t.pt"))
    assert card["training"]["steps"] == 1 and card["training"]["stopped_early"]["of_steps"] == 10
    again = Trainer(cfg(tiny_dataset, tmp_path / "t.ckpt", max_steps=3), progress=False)
    again.load(tmp_path / "t.ckpt")                       # the stop left a checkpoint that resumes
    assert again.step == 1
    again.fit()
    assert again.step == 3 and again.stopped_early is None


def test_the_card_validates_the_final_weights_when_the_last_step_is_no_multiple_of_val_every(tiny_dataset, tmp_path):
    """A run ending between two validations validates its last step (the card showed an older one before, session
    25); so does a resume of a finished run whose checkpoint lacks it; a run that validated its last step does not
    validate it twice."""
    from sogmp_ros.core.models import load_model
    tr = Trainer(cfg(tiny_dataset, tmp_path / "v.ckpt", max_steps=3, val_every=2), progress=False)
    tr.fit()
    assert [h["step"] for h in tr.history if h["kind"] == "val"] == [2, 3]
    _, card = load_model(tr.export(tmp_path / "v.pt"))
    assert card["validation"]["step"] == 3
    tr.history = [h for h in tr.history if not (h["kind"] == "val" and h["step"] == 3)]
    tr.save()                                             # as a checkpoint from before the fix would be
    again = Trainer(cfg(tiny_dataset, tmp_path / "v.ckpt", max_steps=3, val_every=2), progress=False)
    again.load(tmp_path / "v.ckpt")
    again.fit()                                           # no step left to train: only the missing validation
    assert again.step == 3 and [h["step"] for h in again.history if h["kind"] == "val"] == [2, 3]
    exact = Trainer(cfg(tiny_dataset, tmp_path / "w.ckpt", max_steps=4, val_every=2), progress=False)
    exact.fit()
    assert [h["step"] for h in exact.history if h["kind"] == "val"] == [2, 4]


def test_an_epoch_ending_on_a_validation_step_validates_it_once(tiny_dataset, tmp_path):
    """The epoch-end validation and the val_every one fall on the same step when an epoch ends at a multiple of
    val_every: one validation row for that step, and a run ending there adds no third."""
    probe = Trainer(cfg(tiny_dataset, tmp_path / "p.ckpt", batch_size=16), progress=False)
    n = probe.steps_per_epoch
    assert n >= 2
    tr = Trainer(cfg(tiny_dataset, tmp_path / "e.ckpt", batch_size=16, epochs=2, val_every=n), progress=False)
    tr.fit()
    assert tr.step == 2 * n and tr.epoch == 2
    assert [h["step"] for h in tr.history if h["kind"] == "val"] == [n, 2 * n]
    odd = Trainer(cfg(tiny_dataset, tmp_path / "o.ckpt", batch_size=16, epochs=1, val_every=n + 1), progress=False)
    odd.fit()                                             # the epoch end validates; the final check adds nothing
    assert [h["step"] for h in odd.history if h["kind"] == "val"] == [n]


def test_steps_alone_run_that_many_steps_over_several_epochs(tiny_dataset, tmp_path):
    """`sogmp train --steps N` on a set of fewer than N batches trains N steps (session 27: a per-world run asked
    for 1,500 steps stopped silently after the indoor set's 723, one epoch); with --epochs too, the first limit."""
    probe = Trainer(cfg(tiny_dataset, tmp_path / "p.ckpt", batch_size=16), progress=False)
    n = probe.steps_per_epoch
    assert probe.total_steps == n                          # neither: one epoch, as before
    tr = Trainer(cfg(tiny_dataset, tmp_path / "s.ckpt", batch_size=16, max_steps=n + 1), progress=False)
    tr.fit()
    assert n >= 2 and tr.step == n + 1 and tr.epoch == 1 and tr.pos == 16
    capped = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", batch_size=16, max_steps=n + 2, epochs=1), progress=False)
    assert capped.total_steps == n
    args = build_parser("train").parse_args(["train", "--data", "D", "--out", "o.ckpt", "--steps", "1500"])
    assert args.epochs is None and args.steps == 1500


def test_precision_auto_is_bf16_only_where_the_device_runs_it_natively(tiny_dataset, tmp_path, monkeypatch):
    from sogmp_ros.core import pipeline
    from sogmp_ros.learn import train as train_mod
    assert pipeline.resolve_precision("fp32", "cpu") == "fp32" and pipeline.resolve_precision("bf16", "cpu") == "bf16"
    for native, want in ((False, "fp32"), (True, "bf16")):
        monkeypatch.setattr(pipeline.torch.cpu, "_is_amx_tile_supported", lambda: native)
        monkeypatch.setattr(pipeline.torch.cpu, "_is_avx512_bf16_supported", lambda: False)
        assert pipeline.native_bf16("cpu") is native
        tr = train_mod.Trainer(cfg(tiny_dataset, tmp_path / f"{want}.ckpt", precision="auto"), progress=False)
        assert tr.cfg.precision == want                      # what the steps autocast to, and what the card records
        tr.train_step(np.array([0, 7]))


def test_rollout_training_trains_the_rollout_that_eval_scores(tiny_dataset, tmp_path, monkeypatch):
    """--rollout-steps K: the loss is the mean per-step BCE of the K-step rollout that eval runs at
    horizon K (inputs, map and targets in the frame of t+K, each step fed the previous predictions)."""
    from sogmp_ros.core.models import SOGMP
    from sogmp_ros.learn.train import OBSERVED
    monkeypatch.setattr(SOGMP, "reparameterize", staticmethod(lambda mu, logvar, eps=None: mu))   # z = mu
    shipped = os.path.join(os.path.dirname(__file__), "..", "models", "sogmp_pp.pt")   # a model whose steps differ
    tr = Trainer(cfg(tiny_dataset, tmp_path / "r.ckpt", model_type="sogmp++", rollout_steps=3, lr=0.0,
                     init=shipped), progress=False)
    idx = np.array([0, 7, 20, 33])
    grids, m, target = make_batch(tr.pred, tr.train, idx, steps=3)
    assert grids.shape == (4, 10, 64, 64) and m.shape == (4, 64, 64) and target.shape == (4, 3, 64, 64)
    # the evaluation's path, written independently: observe at horizon 3, targets t+1..t+3, the fast rollout
    (layout, b), = list(tr.train.groups(idx))
    obs = tr.pred.observe(b["scans"][:, :OBSERVED], layout, b["poses"][:, :OBSERVED],
                          b["velocities"][:, :OBSERVED], horizon=3)
    truth = tr.pred.targets(b["scans"][:, OBSERVED:OBSERVED + 3], layout, b["poses"][:, OBSERVED:OBSERVED + 3],
                            obs.reference)
    assert torch.equal(obs.grids, grids) and torch.equal(truth, target)
    one = make_batch(tr.pred, tr.train, idx)[2]
    assert not torch.equal(one, target[:, 0])              # t+1 in the frame of t+1 differs from it in t+3's
    tr.model.eval()                                        # batch-norm statistics as the rollout uses them
    monkeypatch.setattr(tr.net, "train", lambda mode=True: tr.net)
    p = tr.pred.rollout(obs, 3, 1, eps=torch.zeros((3, 4, 1, 2, 16, 16)), return_steps=True)[:, :, 0]  # [B,3,X,Y]
    bce = torch.nn.functional.binary_cross_entropy(p.clamp(1e-7, 1 - 1e-7), truth, reduction="sum") / (4 * 3)
    out = tr.train_step(idx)
    assert out["bce"] == pytest.approx(float(bce), rel=1e-3)
    # the mean over the steps is not the first step's loss: later steps of the rollout are harder
    assert out["bce"] > 1.1 * float(torch.nn.functional.binary_cross_entropy(
        p[:, 0].clamp(1e-7, 1 - 1e-7), truth[:, 0], reduction="sum") / 4)


def test_rollout_steps_are_checked_and_recorded(tiny_dataset, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="rollout steps must be 1..10"):
        Trainer(cfg(tiny_dataset, tmp_path / "a.ckpt", rollout_steps=11), progress=False)
    with pytest.raises(ValueError, match="trains one step"):
        Trainer(cfg(tiny_dataset, tmp_path / "b.ckpt", model_type="convlstm", rollout_steps=2), progress=False)
    with monkeypatch.context() as mp:
        mp.setenv("WORLD_SIZE", "2")
        with pytest.raises(ValueError, match="not supported under torchrun"):
            Trainer(cfg(tiny_dataset, tmp_path / "d.ckpt", rollout_steps=2), progress=False)
    tr = Trainer(cfg(tiny_dataset, tmp_path / "c.ckpt", rollout_steps=2, max_steps=2), progress=False)
    tr.fit()
    import json
    card = json.loads((tr.export(tmp_path / "c.pt").with_suffix(".json")).read_text())
    assert card["training"]["rollout_steps"] == 2 and card["training"]["steps"] == 2
