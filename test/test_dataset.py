"""Dataset directories: windows never cross episodes, splits, memmap I/O, OGM-datasets layout, `sogmp sim`."""
import argparse
import json
import math

import numpy as np
import pytest

from sogmp_ros.data.dataset import (
    DatasetError,
    DatasetWriter,
    WindowIndex,
    load_dataset,
    split_episodes,
    window_starts,
    write_dataset,
)


def test_window_starts_hand_example():
    ep = np.array([0] * 25 + [1] * 30 + [2] * 10, dtype=np.int32)
    s = window_starts(ep, 20)
    np.testing.assert_array_equal(s, np.r_[0:6, 25:36])  # 6 + 11 windows, none in the 10-frame episode
    np.testing.assert_array_equal(window_starts(ep, 20, stride=5), [0, 5, 25, 30, 35])
    np.testing.assert_array_equal(window_starts(ep, 20, allowed=[1]), np.r_[25:36])
    # an id that comes back later is a separate run
    ep2 = np.array([0] * 20 + [1] * 5 + [0] * 21)
    np.testing.assert_array_equal(window_starts(ep2, 20), [0, 25, 26])
    assert len(window_starts(np.zeros(19), 20)) == 0


def test_split_by_episode_follows_the_paper_fractions():
    lengths = [1000] * 95  # 95 episodes of 1000 frames ~ the paper's 94,891 frames
    ep = np.repeat(np.arange(95), lengths)
    sp = split_episodes(ep)
    assert sorted(sp["train"] + sp["val"] + sp["test"]) == list(range(95))
    assert not set(sp["train"]) & set(sp["val"]) and not set(sp["val"]) & set(sp["test"])
    # 67,000 / 10,891 / 17,000 of 94,891 -> 67 / 11 / 17 episodes of 1000 frames
    assert (len(sp["train"]), len(sp["val"]), len(sp["test"])) == (67, 11, 17)
    small = split_episodes(np.repeat([5, 6, 7], 100))
    assert small == {"train": [5], "val": [6], "test": [7]}  # every split gets an episode
    assert split_episodes(np.repeat([5, 6, 7], 100), (0, 0, 1)) == {"train": [], "val": [], "test": [5, 6, 7]}


def _toy_arrays(n_per_ep=(30, 45, 25, 60), beams=16):
    ep = np.repeat(np.arange(len(n_per_ep), dtype=np.int32), n_per_ep)
    n = len(ep)
    k = np.arange(n, dtype=np.float32)
    scans = np.tile(k[:, None], (1, beams)) + np.arange(beams, dtype=np.float32) / 100  # frame id in the value
    scans[::7, 3] = np.inf
    poses = np.stack([k, -k, np.zeros(n, np.float32)], 1)
    vels = np.stack([k / 10, np.ones(n, np.float32)], 1)
    stamps = np.arange(n) * 0.1
    meta = {"angle_min": -1.0, "angle_increment": 2.0 / (beams - 1), "range_max": 30.0, "dt": 0.1,
            "source": "test"}
    return scans, poses, vels, stamps, ep, meta


def test_write_read_memmap_roundtrip(tmp_path):
    scans, poses, vels, stamps, ep, meta = _toy_arrays()
    peds = np.random.default_rng(0).normal(size=(len(ep), 3, 2)).astype(np.float32)
    write_dataset(tmp_path / "d", scans, poses, vels, stamps, ep, meta, pedestrians=peds)
    d = load_dataset(tmp_path / "d")
    assert isinstance(d.scans, np.memmap) and d.scans.dtype == np.float32
    np.testing.assert_array_equal(d.scans, scans)
    np.testing.assert_array_equal(d.poses, poses)
    np.testing.assert_array_equal(d.velocities, vels)
    np.testing.assert_array_equal(d.stamps, stamps)
    assert d.stamps.dtype == np.float64 and d.episodes.dtype == np.int32
    np.testing.assert_array_equal(d.extras["pedestrians"], peds)
    m = json.loads((tmp_path / "d" / "meta.json").read_text())
    assert m["num_beams"] == 16 and m["num_frames"] == 160
    assert m["episodes"] == {"0": 30, "1": 45, "2": 25, "3": 60}
    assert sorted(sum(m["splits"].values(), [])) == [0, 1, 2, 3]
    np.testing.assert_allclose(d.angles[[0, -1]], [-1.0, 1.0])
    # refuses to overwrite, and complains about short writes
    with pytest.raises(DatasetError, match="not empty"):
        write_dataset(tmp_path / "d", scans, poses, vels, stamps, ep, meta)
    w = DatasetWriter(tmp_path / "e", 10, 16, meta)
    w.write(scans=scans[:5], poses=poses[:5], velocities=vels[:5], stamps=stamps[:5], episodes=ep[:5])
    with pytest.raises(DatasetError, match="5 of 10 frames"):
        w.close()


def test_window_dataset_never_crosses_episodes(tmp_path):
    torch = pytest.importorskip("torch")
    from sogmp_ros.data import WindowDataset

    scans, poses, vels, stamps, ep, meta = _toy_arrays()
    write_dataset(tmp_path / "d", scans, poses, vels, stamps, ep, meta, split_fractions=(0.5, 0.25, 0.25))
    ds = WindowDataset(tmp_path / "d")
    assert isinstance(ds, torch.utils.data.Dataset)
    assert len(ds) == (30 - 19) + (45 - 19) + (25 - 19) + (60 - 19)
    for i in range(len(ds)):
        item = ds[i]
        assert item["scans"].shape == (20, 16) and item["scans"].dtype == torch.float32
        assert item["poses"].shape == (20, 3) and item["velocities"].shape == (20, 2)
        frames = item["scans"][:, 0].numpy().astype(int)  # each scan holds its frame id
        assert np.all(np.diff(frames) == 1)
        assert len(set(ep[frames])) == 1, f"window {i} crosses an episode boundary"
        np.testing.assert_array_equal(item["poses"].numpy(), poses[frames])
    # batched access equals item access
    b = ds.get_batch([0, 5, len(ds) - 1])
    assert b["scans"].shape == (3, 20, 16)
    torch.testing.assert_close(b["velocities"][2], ds[len(ds) - 1]["velocities"])
    # splits are disjoint in episodes
    seen = {}
    for split in ("train", "val", "test"):
        w = WindowIndex(tmp_path / "d", split=split)
        seen[split] = set(ep[w.starts])
        assert len(w) > 0
    assert not (seen["train"] & seen["val"]) and not (seen["val"] & seen["test"]) and not (seen["train"] & seen["test"])
    loader = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True)
    assert next(iter(loader))["scans"].shape == (8, 20, 16)


def _write_ogm_split(root, split, n, rng, start=0):
    for folder in ("scans", "positions", "velocities"):
        (root / split / folder).mkdir(parents=True)
    names = [f"{start + k:06d}.npy" for k in range(n)]
    for folder, size in (("scans", 1080), ("positions", 3), ("velocities", 2)):
        (root / split / folder / f"{split}.txt").write_text("\n".join(names) + "\n")
    frames = []
    for k, name in enumerate(names):
        scan = rng.uniform(0.5, 25, 1080)
        scan[k % 1080] = np.nan
        scan[(k + 1) % 1080] = 30.0  # the range limit: no return
        pos = np.array([start + k, 2.0 * k, 0.01 * k])
        vel = np.array([0.5, -0.1])
        np.save(root / split / "scans" / name, scan)
        np.save(root / split / "positions" / name, pos)
        np.save(root / split / "velocities" / name, vel)
        frames.append((scan, pos, vel))
    return frames


def test_ogm_datasets_layout(tmp_path):
    rng = np.random.default_rng(0)
    root = tmp_path / "OGM-Turtlebot2"
    train = _write_ogm_split(root, "train", 25, rng)
    _write_ogm_split(root, "val", 21, rng, start=100)
    _write_ogm_split(root, "test", 22, rng, start=200)
    d = load_dataset(root)
    assert len(d) == 68 and d.num_beams == 1080
    assert d.meta["angle_min"] == pytest.approx(-math.radians(135))
    assert d.meta["angle_increment"] == pytest.approx(math.radians(270) / 1079)
    np.testing.assert_array_equal(np.bincount(d.episodes), [25, 21, 22])
    assert d.meta["splits"] == {"train": [0], "val": [1], "test": [2]}
    s0, p0, v0 = train[3]
    expect = s0.astype(np.float32)
    expect[~(np.isfinite(s0) & (s0 < 30))] = np.inf  # NaN and 30 m become "no return"
    np.testing.assert_array_equal(d.scans[3], expect)
    np.testing.assert_allclose(d.poses[3], p0, rtol=1e-6)
    np.testing.assert_allclose(d.velocities[3], v0, rtol=1e-6)
    assert np.isinf(d.scans[3, 3]) and np.isinf(d.scans[3, 4])
    # windows per split, never across the split folders
    assert len(WindowIndex(d, split="train")) == 6
    assert len(WindowIndex(d, split="val")) == 2
    assert len(WindowIndex(d)) == 6 + 2 + 3
    # one split folder alone
    t = load_dataset(root / "test")
    assert len(t) == 22 and t.meta["split_name"] == "test"
    # a listed frame that is missing is named in the error
    (root / "val" / "positions" / "000105.npy").unlink()
    with pytest.raises(DatasetError, match="000105.npy: listed but missing"):
        load_dataset(root)


def test_bad_dataset_directories(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        load_dataset(tmp_path / "nope")
    scans, poses, vels, stamps, ep, meta = _toy_arrays()
    write_dataset(tmp_path / "d", scans, poses, vels, stamps, ep, meta)
    (tmp_path / "d" / "poses.npy").unlink()
    with pytest.raises(DatasetError, match=r"poses\.npy: missing"):
        load_dataset(tmp_path / "d")
    write_dataset(tmp_path / "e", scans, poses, vels, stamps, ep, meta)
    np.save(tmp_path / "e" / "velocities.npy", vels[:10])
    with pytest.raises(DatasetError, match=r"velocities\.npy: shape"):
        load_dataset(tmp_path / "e")
    (tmp_path / "f").mkdir()
    with pytest.raises(DatasetError, match="neither"):
        load_dataset(tmp_path / "f")


# ----------------------------------------------------------------------------------------------
# sogmp sim


def _sim_args(argv):
    from sogmp_ros.cli import sim

    p = argparse.ArgumentParser()
    sim.add_arguments(p)
    return sim, p.parse_args(argv)


def test_sim_same_seed_gives_byte_identical_dataset(tmp_path):
    common = ["--frames", "160", "--episode-frames", "60", "--peds", "8", "--beams", "360", "--scenario", "indoor"]
    sim, a = _sim_args(common + ["--seed", "4", "--out", str(tmp_path / "a")])
    assert sim.run(a) == 0
    _, b = _sim_args(common + ["--seed", "4", "--out", str(tmp_path / "b"), "--workers", "2"])
    assert sim.run(b) == 0
    _, c = _sim_args(common + ["--seed", "5", "--out", str(tmp_path / "c")])
    assert sim.run(c) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["episodes.npy", "meta.json", "pedestrians.npy", "poses.npy", "scans.npy", "stamps.npy",
                     "velocities.npy"]
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "scans.npy").read_bytes() != (tmp_path / "c" / "scans.npy").read_bytes()
    d = load_dataset(tmp_path / "a")
    assert d.scans.shape == (160, 360)
    np.testing.assert_array_equal(np.bincount(d.episodes), [60, 60, 40])
    assert d.meta["num_beams"] == 360 and d.meta["angle_increment"] == pytest.approx(math.radians(270) / 359)
    assert d.meta["robot"]["name"] == "spot" and d.meta["scenario"]["name"] == "indoor"
    assert np.isfinite(d.scans).mean() > 0.9  # indoors nearly every beam hits something within 30 m


def test_sim_cli_errors(tmp_path, capsys):
    sim, a = _sim_args(["--frames", "10"])
    assert sim.run(a) == 2
    assert "nothing to write" in capsys.readouterr().err
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "junk").write_text("x")
    _, a = _sim_args(["--frames", "10", "--out", str(tmp_path / "x")])
    assert sim.run(a) == 1
    assert "not empty" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _sim_args(["--episode-frames", "5"])


def test_sim_cli_bag_and_preview(tmp_path):
    from PIL import Image

    from sogmp_ros.data.bags import iter_scan_odom

    sim, a = _sim_args(["--frames", "30", "--peds", "4", "--seed", "2", "--bag", str(tmp_path / "run.bag"),
                        "--topics", "scand-jackal", "--preview", str(tmp_path / "p.gif"), "--preview-frames", "5"])
    assert sim.run(a) == 0
    msgs = list(iter_scan_odom(tmp_path / "run.bag", "/velodyne_2dscan", "/jackal_velocity_controller/odom"))
    assert len(msgs) == 60
    with Image.open(tmp_path / "p.gif") as im:
        assert im.n_frames == 5
