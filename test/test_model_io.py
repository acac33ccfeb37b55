"""Model files: fp16 round trip, model card, and one clear ModelLoadError per bad file."""
import json
from dataclasses import asdict

import pytest
import torch

from sogmp_ros.core.models import FORMAT, SOGMP, ModelConfig, ModelLoadError, load_model, save_model


def _trained_like(kind, seed=0):
    """A model with non-trivial BatchNorm statistics (as after training)."""
    torch.manual_seed(seed)
    m = SOGMP(ModelConfig(kind)).train()
    x = (torch.rand(4, 3, 64, 64) > 0.9).float()
    mp = torch.rand(4, 64, 64) if kind == "sogmp++" else None
    with torch.no_grad():
        m(x, mp)
    return m.eval()


@pytest.mark.parametrize("kind", ["sogmp", "sogmp++"])
def test_round_trip_fp16(tmp_path, kind):
    m = _trained_like(kind)
    path = save_model(tmp_path / "m.pt", m, {"training_data": ["lobby/train"], "steps": 12})
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == FORMAT and raw["config"] == asdict(m.cfg)
    assert raw["state_dict"]["cell.conv.weight"].dtype == torch.float16
    card = json.loads(path.with_suffix(".json").read_text())
    assert card["steps"] == 12 and card["config"]["model_type"] == kind
    assert card["architecture"]["parameters"] == {"sogmp": 730_245, "sogmp++": 731_269}[kind]

    m2, card2 = load_model(path, expected_type=kind)
    assert card2 == card and not m2.training
    assert all(p.dtype == torch.float32 for p in m2.parameters())
    x = (torch.rand(2, 10, 64, 64, generator=torch.Generator().manual_seed(1)) > 0.9).float()
    mp = torch.rand(2, 64, 64) if kind == "sogmp++" else None
    eps = torch.randn(2, 2, 16, 16, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        a, mu_a, _ = m(x, mp, eps)
        b, mu_b, _ = m2(x, mp, eps)
    assert (a - b).abs().max() < 1e-2 and (mu_a - mu_b).abs().max() < 2e-2
    assert not torch.equal(a, torch.full_like(a, 0.5))


def test_card_falls_back_to_embedded_copy(tmp_path):
    path = save_model(tmp_path / "m.pt", _trained_like("sogmp"), {"note": "x"})
    path.with_suffix(".json").unlink()
    _, card = load_model(path)
    assert card["note"] == "x" and card["format"] == FORMAT


def _expect_error(path, match, **kw):
    with pytest.raises(ModelLoadError, match=match) as e:
        load_model(path, **kw)
    msg = str(e.value)
    assert str(path) in msg and "\n" not in msg and isinstance(e.value, RuntimeError)
    return msg


def test_missing_file(tmp_path):
    _expect_error(tmp_path / "nope.pt", "model file not found")


def test_truncated_and_garbage_files(tmp_path):
    good = save_model(tmp_path / "good.pt", _trained_like("sogmp"), {})
    data = good.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    _expect_error(tmp_path / "trunc.pt", "not a readable torch file")
    (tmp_path / "text.pt").write_text("hello, I am not a model\n")
    _expect_error(tmp_path / "text.pt", "not a readable torch file")


def test_wrong_content(tmp_path):
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    _expect_error(tmp_path / "tensor.pt", "holds a Tensor")
    m = _trained_like("sogmp")
    torch.save({"model": m.state_dict(), "epoch": 3}, tmp_path / "raw.pt")   # e.g. a raw checkpoint
    msg = _expect_error(tmp_path / "raw.pt", "format None")
    assert "'epoch'" in msg and FORMAT in msg
    torch.save({"format": "sogmp_ros/0", "config": {}, "state_dict": {}}, tmp_path / "old.pt")
    _expect_error(tmp_path / "old.pt", "format 'sogmp_ros/0'")


def test_wrong_model_type(tmp_path):
    path = save_model(tmp_path / "pp.pt", _trained_like("sogmp++"), {})
    msg = _expect_error(path, "model type is 'sogmp\\+\\+'", expected_type="sogmp")
    assert "of type 'sogmp'" in msg
    load_model(path, expected_type="sogmp++")  # the right type loads


def test_state_dict_mismatch(tmp_path):
    path = save_model(tmp_path / "m.pt", _trained_like("sogmp"), {})
    payload = torch.load(path, weights_only=True)
    pp = _trained_like("sogmp++").state_dict()
    bad = dict(payload, state_dict={k: v.half() for k, v in pp.items()})    # SOGMP++ weights, SOGMP config
    torch.save(bad, tmp_path / "shape.pt")
    _expect_error(tmp_path / "shape.pt", r"shape mismatch \['encoder.conv.0.weight \[64, 33, 4, 4\] vs \[64, 32, 4, 4\]'")
    sd = dict(payload["state_dict"])
    del sd["decoder.proj.bias"]
    sd["extra.weight"] = torch.zeros(1)
    torch.save(dict(payload, state_dict=sd), tmp_path / "keys.pt")
    _expect_error(tmp_path / "keys.pt", r"missing keys \['decoder.proj.bias'\]; unexpected keys \['extra.weight'\]")
    cfg = dict(payload["config"], hidden="many")
    torch.save(dict(payload, config=dict(cfg, model_type="vae")), tmp_path / "cfg.pt")
    _expect_error(tmp_path / "cfg.pt", "bad config")


def test_corrupt_card(tmp_path):
    path = save_model(tmp_path / "m.pt", _trained_like("sogmp"), {})
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(ModelLoadError, match="unreadable model card") as e:
        load_model(path)
    assert "m.json" in str(e.value)


def test_fp16_overflow_is_refused(tmp_path):
    m = _trained_like("sogmp")
    with torch.no_grad():
        m.decoder.proj.bias[0] = 1e6
    with pytest.raises(ValueError, match="overflows fp16"):
        save_model(tmp_path / "m.pt", m, {})
    assert not (tmp_path / "m.pt").exists()


def test_skip_model_round_trip_and_an_old_file_without_the_flag(tmp_path):
    """A model with the skip head saves and loads with its head (card says so); a file whose config
    predates the flag (no "skip" key) loads as the authors' network; a skip file whose head weights
    were stripped is refused by name."""
    torch.manual_seed(0)
    m = SOGMP(ModelConfig("sogmp++", skip=True)).eval()
    with torch.no_grad():
        m.skip.net[-1].weight.normal_(0, 0.1)
    path = save_model(tmp_path / "s.pt", m, {})
    m2, card = load_model(path, expected_type="sogmp++")
    assert m2.cfg.skip and torch.allclose(m2.skip.net[-1].weight, m.skip.net[-1].weight, atol=1e-3)
    assert "skip head (4913 parameters" in card["architecture"]["note"]
    assert card["architecture"]["parameters"] == 731_269 + 4913
    payload = torch.load(path, weights_only=True)
    sd = {k: v for k, v in payload["state_dict"].items() if not k.startswith("skip.")}
    torch.save(dict(payload, state_dict=sd), tmp_path / "stripped.pt")
    _expect_error(tmp_path / "stripped.pt", r"missing keys \['skip.net.0.weight'")
    old_cfg = {k: v for k, v in payload["config"].items() if k not in ("skip", "skip_channels")}
    torch.save(dict(payload, config=old_cfg, state_dict=sd), tmp_path / "old.pt")
    old, _ = load_model(tmp_path / "old.pt")
    assert not old.cfg.skip and old.skip is None
