"""Put evaluation summaries into a model card: python docs/card_eval.py MODEL.pt KEY=metrics.json[:label] ...
(an eval directory's metrics.json, or a replay's summary JSON; KEY names the entry in the card's "evaluation")."""
import json, sys
from sogmp_ros.core.models import load_model, save_model
path = sys.argv[1]
model, card = load_model(path)
ev = card.get("evaluation", {}) if isinstance(card.get("evaluation"), dict) else {}
for arg in sys.argv[2:]:
    key, spec = arg.split("=", 1)
    f, _, label = spec.partition(":")
    d = json.load(open(f))
    if "per_horizon" in d:     # replay
        ph = d["per_horizon"]
        ev[key] = {"kind": "replay", "bag": d["bag"], "samples": d["samples"], "horizon": d["horizon"], "every": d["every"],
                   "predictions": d["predictions"],
                   **{n: {m: ph[n][m]["mean"] for m in ("wmse", "ssim", "ospa")} for n in ("model", "last-frame", "last-or-map")}}
    else:
        ms = d["models"]
        lab = label or next(k for k in ms if ":" in k)
        ev[key] = {"kind": "eval", "data": d["data"], "split": d["split"], "windows": d["windows"], "samples": d["samples"],
                   "horizons": d["horizons"],
                   **{n: {m: ms[n][m]["mean"] for m in ("wmse", "ssim", "ospa")} for n in (lab, "last-frame") if n in ms}}
card["evaluation"] = ev
save_model(path, model, card)
print("updated", path, list(ev))
