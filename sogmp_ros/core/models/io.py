"""Model files: ``models/<name>.pt`` (torch) plus a JSON model card ``models/<name>.json``.

The torch file is a plain dict, readable with ``torch.load(weights_only=True)``:

    {"format": "sogmp_ros/1",
     "config": dataclasses.asdict(ModelConfig),
     "state_dict": {name: tensor}   # floating tensors stored as fp16, others (BN counters) as is
     "card": {...}}                 # copy of the JSON card, used when the .json file is missing

Loading casts the weights back to fp32. Every failure raises :class:`ModelLoadError`, one line
naming the file and what was expected.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

import torch

from .sogmp import (AUTHORS_PARAMETER_COUNTS, PAPER_PARAMETER_COUNTS, SOGMP, ModelConfig,
                    num_parameters)
from .student import STUDENT_TYPES, SOGMPStudent, StudentConfig
from .baselines import BASELINE_PARAMETER_COUNTS, BASELINE_TYPES, PAPER_BASELINE_PARAMETER_COUNTS
from .convlstm import ConvLSTMBaseline, ConvLSTMConfig
from .deeptracking import DeepTrackingBaseline, DeepTrackingConfig
from .phydnet import PhyDNetBaseline, PhyDNetConfig

# the paper's learned baselines: model_type -> (network, config)
BASELINES = {"convlstm": (ConvLSTMBaseline, ConvLSTMConfig), "phydnet": (PhyDNetBaseline, PhyDNetConfig),
             "deeptracking": (DeepTrackingBaseline, DeepTrackingConfig)}
_BASELINE_NOTES = {
    "convlstm": "ConvLSTM encoder-forecaster (Shi et al. 2015), written from that paper "
                "(sogmp_ros/core/models/convlstm.py); widths 128-128-64 chosen near the SOGMP paper's Table 1",
    "phydnet": "PhyDNet, PhyCell + ConvLSTM (Le Guen & Thome 2020), written from that paper "
               "(sogmp_ros/core/models/phydnet.py); widths chosen near the SOGMP paper's Table 1",
    "deeptracking": "DeepTracking recurrent belief tracker (Ondruska & Posner 2016) with gated (GRU-form) "
                    "recurrences, written from that paper (sogmp_ros/core/models/deeptracking.py); widths "
                    "chosen near the SOGMP paper's Table 1",
}

FORMAT = "sogmp_ros/1"


class ModelLoadError(RuntimeError):
    """A model file is missing, unreadable or not the model that was asked for."""


def _one_line(s) -> str:
    return " ".join(str(s).split())


def _jsonable(obj):
    """Card values -> plain JSON types (numpy / torch scalars and arrays included)."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"model card value of type {type(obj).__name__} is not JSON serialisable")


def build_model(config: dict):
    """A fresh network for a stored config dict (the type picks the module); ValueError if invalid."""
    if config.get("model_type") in STUDENT_TYPES:
        return SOGMPStudent(StudentConfig.from_dict(config))
    if config.get("model_type") in BASELINES:
        net, conf = BASELINES[config["model_type"]]
        return net(conf.from_dict(config))
    return SOGMP(ModelConfig.from_dict(config))


def _architecture(model) -> dict:
    t = model.cfg.model_type
    if t in STUDENT_TYPES:
        return {"model_type": t, "parameters": num_parameters(model),
                "note": "distilled SOGMP++ student (ours, sogmp_ros/core/models/student.py): "
                        "one pass per step predicts the teacher's sample mean and std"}
    if t in BASELINE_TYPES:
        return {"model_type": t, "parameters": num_parameters(model),
                "package_parameters": BASELINE_PARAMETER_COUNTS[t],
                "paper_table_parameters": PAPER_BASELINE_PARAMETER_COUNTS[t],
                "note": _BASELINE_NOTES[t] + "; deterministic: one prediction per step (std 0), the predicted "
                        "grid fed back; takes no local map"}
    return {
        "model_type": t,
        "parameters": num_parameters(model),
        "authors_code_parameters": AUTHORS_PARAMETER_COUNTS[t],
        "paper_table_parameters": PAPER_PARAMETER_COUNTS.get(t, PAPER_PARAMETER_COUNTS["sogmp"]),
        "note": ("layer structure of the authors' public code (TempleRAIL/SOGMP); the paper's table "
                 "quotes ~8.8M parameters, the public code and this model have ~0.73M"
                 + (f"; plus a full-resolution skip head ({num_parameters(model.skip)} parameters, ours, "
                    "not in the paper or the authors' code)" if model.skip is not None else "")),
    }


def save_model(path, model: SOGMP, card: dict | None = None) -> Path:
    """Write ``path`` (torch) and ``path.with_suffix('.json')`` (card); returns the torch path.

    The card gets an ``architecture`` entry (parameter count vs the authors' code and the paper)
    unless it has one; ``format`` and ``config`` are always set from the model. Writes are atomic
    (temporary file + rename). Raises ValueError if a weight does not fit in fp16.
    """
    path = Path(path)
    cfg = model.cfg
    state = {}
    for k, v in model.state_dict().items():
        v = v.detach().cpu()
        if v.is_floating_point():
            h = v.half()
            if not torch.isfinite(h).all() and torch.isfinite(v).all():
                raise ValueError(f"{path}: weight {k} overflows fp16 (max |w| = {v.abs().max().item():.3g})")
            v = h
        state[k] = v.contiguous()
    full_card = {"architecture": _architecture(model), **(card or {})}
    full_card["format"] = FORMAT
    full_card["config"] = asdict(cfg)
    full_card = json.loads(json.dumps(full_card, default=_jsonable))  # plain types only
    payload = {"format": FORMAT, "config": asdict(cfg), "state_dict": state, "card": full_card}

    path.parent.mkdir(parents=True, exist_ok=True)
    card_path = path.with_suffix(".json")
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    tmp = card_path.with_name(card_path.name + ".tmp")
    tmp.write_text(json.dumps(full_card, indent=2) + "\n")
    os.replace(tmp, card_path)
    return path


def load_model(path, expected_type: str | None = None, device="cpu"):
    """Load a file written by :func:`save_model` -> (model in eval mode, fp32, on device; card)."""
    path = Path(path)
    want = f"a {FORMAT} model" + (f" of type {expected_type!r}" if expected_type else "")

    def fail(why):
        raise ModelLoadError(_one_line(f"{path}: {why}; expected {want}"))

    if not path.is_file():
        fail("model file not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, not a torch file, disallowed pickle globals, ...
        detail = _one_line(e)
        detail = detail if len(detail) <= 100 else detail[:97] + "..."
        fail(f"not a readable torch file (corrupt or truncated? {type(e).__name__}: {detail})")
    if not isinstance(payload, dict):
        fail(f"file holds a {type(payload).__name__}, not a dict")
    if payload.get("format") != FORMAT:
        keys = sorted(map(str, payload))[:6]
        fail(f"format {payload.get('format')!r} (top-level keys {keys})")
    try:
        model = build_model(dict(payload["config"]))
    except Exception as e:
        fail(f"bad config ({_one_line(e)})")
    cfg = model.cfg
    if expected_type is not None and cfg.model_type != expected_type:
        fail(f"model type is {cfg.model_type!r}")

    state = payload.get("state_dict")
    if not isinstance(state, dict):
        fail("no state_dict")
    ref = model.state_dict()
    missing = [k for k in ref if k not in state]
    unexpected = [k for k in state if k not in ref]
    shapes = [f"{k} {list(state[k].shape)} vs {list(ref[k].shape)}"
              for k in ref if k in state and tuple(state[k].shape) != tuple(ref[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing keys {missing[:3]}{' ...' if len(missing) > 3 else ''}")
        if unexpected:
            parts.append(f"unexpected keys {unexpected[:3]}{' ...' if len(unexpected) > 3 else ''}")
        if shapes:
            parts.append(f"shape mismatch {shapes[:3]}{' ...' if len(shapes) > 3 else ''}")
        fail("state dict does not match the config (" + "; ".join(parts) + ")")
    state = {k: (v.float() if v.is_floating_point() else v) for k, v in state.items()}
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        fail(f"non-finite weights in {bad[:3]}")
    model.load_state_dict(state, strict=True)
    model.to(device).eval()

    card_path = path.with_suffix(".json")
    if card_path.is_file():
        try:
            card = json.loads(card_path.read_text())
        except (OSError, ValueError) as e:
            raise ModelLoadError(_one_line(f"{card_path}: unreadable model card ({e}); "
                                           f"expected the JSON card written beside {path.name}"))
    else:
        card = dict(payload.get("card") or {})
    return model, card
