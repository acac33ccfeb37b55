"""Every model shipped in models/ is what the brief asks of one: an fp16 state dict under 10 MB that loads as its
card says, with a JSON card naming its training data and steps."""
import json
from pathlib import Path

import pytest
import torch

from sogmp_ros.core.models import load_model

MODELS = sorted((Path(__file__).resolve().parents[1] / "models").glob("*.pt"))


def test_there_are_shipped_models():
    assert {"sogmp_pp.pt", "sogmp.pt", "sogmp_student.pt"} <= {p.name for p in MODELS}


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.name)
def test_shipped_model_is_small_fp16_and_carded(path):
    assert path.stat().st_size < 10 * 1024 * 1024
    payload = torch.load(path, map_location="cpu", weights_only=True)
    floats = [v for v in payload["state_dict"].values() if v.is_floating_point()]
    assert floats and all(v.dtype == torch.float16 for v in floats)
    card = json.loads(path.with_suffix(".json").read_text())
    model, loaded_card = load_model(path)
    assert card["model_type"] == model.cfg.model_type == loaded_card["model_type"]
    train = card["training"]
    assert train["data"] and int(train["steps"]) > 0
    assert sum(p.numel() for p in model.parameters()) == card["parameters"]
