"""`sogmp bench --what node`: the live node fed the demo bag over DDS reports its own latency."""
from sogmp_ros.paths import demo_bag
from sogmp_ros.tools.node_bench import NAMESPACE, bench_node


def test_node_bench_plays_the_demo_bag_into_a_namespaced_node():
    bag = demo_bag()
    assert bag is not None, "data/demo_jackal.bag must ship with the package"
    r = bench_node(bag, "/velodyne_2dscan", "/jackal_velocity_controller/odom", model_type="sogmp",
                   num_samples=2, horizon=1, loops=1)
    assert NAMESPACE.startswith("/") and r["model_type"] == "sogmp" and r["compiled"] is False
    # the 12 s bag at 10 Hz gives ~110 full windows; each is published or dropped while busy
    assert r["windows"] >= 100 and r["published"] >= 1
    assert r["published"] + r["dropped"] <= r["windows"]
    assert 0 < r["compute_ms"] <= r["latency_ms"] + 1e-6


def test_soak_runs_the_node_on_a_looping_40hz_stream_and_reports_bounded_memory(tmp_path):
    """`sogmp bench --what soak` in miniature: 0.4 min of the demo bag as a 40 Hz lidar (every scan sent 4
    times 25 ms apart), looped; the report has the fields the soak figures in docs/performance.md come from."""
    import torch

    from sogmp_ros.core.models import SOGMPStudent, save_model
    from sogmp_ros.tools.soak import soak_node
    torch.manual_seed(0)
    path = save_model(tmp_path / "student.pt", SOGMPStudent(), {})
    r = soak_node(demo_bag(), "/velodyne_2dscan", "/jackal_velocity_controller/odom", minutes=0.4, scan_repeat=4,
                  params={"model_type": "sogmp_student", "model_path": str(path), "horizon": 6}, sample_every=5,
                  progress=False)
    assert r["exceptions"] == 0 and r["scan_rate_hz"] == 40.0
    # 24 s of a 12 s bag: 2 loops; 40 scans/s are thinned to 10 frames/s, so ~10 windows/s minus the
    # window refill after the loop's jump back in time
    assert r["messages_sent"] > 24 * 40
    assert 150 <= r["windows"] <= 240, r["windows"]
    assert r["warnings"].get("time_backwards", 0) >= 1, r["warnings"]        # the loop's jump back
    assert r["published"] >= 1 and r["published"] + r["dropped_windows"] <= r["windows"]
    assert r["latency_ms"]["p50"] <= r["latency_ms"]["p99"] <= r["latency_ms"]["max"]
    assert 0 < r["rss_mb"]["start"] <= r["rss_mb"]["max"] and len(r["rss_mb"]["samples"]) >= 3


# ---- `sogmp bench --what models`: Table 1 of the paper (parameters and inference speed of every model) ----

def _fresh_parameters(model_type):
    import torch

    from sogmp_ros.core.models import build_model
    torch.manual_seed(1)                        # another seed than the bench's: the count must not depend on it
    return sum(p.numel() for p in build_model({"model_type": model_type}).parameters())


def test_models_bench_covers_every_model_type_with_its_parameters_and_table1_figure():
    from sogmp_ros.cli.bench import MODELS_BENCH_TYPES, build_bench_model, paper_parameters
    from sogmp_ros.core.models import (BASELINE_PARAMETER_COUNTS, BASELINE_TYPES, MODEL_TYPES,
                                       PAPER_BASELINE_PARAMETERS, STUDENT_TYPES, num_parameters)
    assert set(MODELS_BENCH_TYPES) == set(MODEL_TYPES) | set(STUDENT_TYPES) | set(BASELINE_TYPES)
    assert len(MODELS_BENCH_TYPES) == 7
    for t in MODELS_BENCH_TYPES:
        assert num_parameters(build_bench_model(t)) == _fresh_parameters(t), t
    for t in BASELINE_TYPES:
        assert _fresh_parameters(t) == BASELINE_PARAMETER_COUNTS[t]
        assert paper_parameters(t) == round(PAPER_BASELINE_PARAMETERS[t])
    assert paper_parameters("sogmp") == 8_840_000 and paper_parameters("sogmp++") == 8_850_000
    assert paper_parameters("sogmp_nemc") is None and paper_parameters("sogmp_student") is None


def test_bench_what_models_smoke_writes_json_and_prints_the_markdown_table(tmp_path, capsys):
    """One round of the CLI on a reduced model list (one sampling model with the openvino variants, the
    student; the baselines, 0.4-3 s a forward here, are counted in the test above and DeepTracking timed
    in the next one): every requested variant has a positive time or an error entry."""
    import argparse
    import importlib.util
    import json

    from sogmp_ros.cli import bench
    types = ["sogmp++", "sogmp_student"]
    p = argparse.ArgumentParser()
    bench.add_arguments(p)
    args = p.parse_args(["--what", "models", "--model-types", ",".join(types), "--repeats", "1",
                         "--out", str(tmp_path)])
    assert bench.run(args) == 0
    printed = capsys.readouterr().out
    res = json.loads((tmp_path / "bench.json").read_text())["models"]
    assert res["types"] == types and res["rounds"] == 1 and "job" in res and res["threads"] >= 1
    ov = importlib.util.find_spec("onnx") is not None and importlib.util.find_spec("openvino") is not None
    for t in types:
        e = res[t]
        assert set(e) == {"parameters", "paper_parameters", "variants", "errors", "skipped"}
        assert e["parameters"] == _fresh_parameters(t)
        assert (e["paper_parameters"] is None) == (t == "sogmp_student")
        requested = ["torch/fp32", "torch/bf16", "cuda/fp32", "cuda/fp16"]
        if t == "sogmp++":
            requested += ["openvino/fp32", "openvino/bf16"]
        for k in requested:
            if k in e["variants"]:
                assert e["variants"][k]["ms"] > 0 and abs(e["variants"][k]["fps"] - 1e3 / e["variants"][k]["ms"]) < 0.1
            else:
                assert k in e["errors"] or k in e["skipped"], (t, k, e)
        assert set(e["variants"]) | set(e["errors"]) | set(e["skipped"]) == set(requested), (t, e)
        assert "torch/fp32" in e["variants"], e["errors"]
        if t == "sogmp++" and not ov:
            assert "not installed" in e["skipped"]["openvino/fp32"]
    # the markdown table: printed after the JSON, kept in bench.json and models.md, one row per model
    table = res["table"]
    assert table in printed and (tmp_path / "models.md").read_text().strip() == table
    rows = table.splitlines()
    assert rows[0].startswith("| model | parameters | paper (Table 1) | FPS torch/fp32 | FPS torch/bf16")
    assert len(rows) == 2 + len(types)
    assert rows[2].startswith("| sogmp++ | 731,269 (0.73M) | 8.85M |")
    assert rows[3].startswith(f"| sogmp_student | {_fresh_parameters('sogmp_student'):,} (0.06M) | - |")


def test_bench_models_deeptracking_cuda_variants_and_bad_types():
    """DeepTracking timed once per variant (no warm-up); the CUDA code path forced on: without a GPU each
    CUDA variant is an error entry, not a crash (with one, a time); an unknown model type is refused."""
    import pytest

    from sogmp_ros.cli.bench import bench_models, model_variants
    from sogmp_ros.core.models import BASELINE_PARAMETER_COUNTS
    res = bench_models(1, types=["deeptracking"], engines=("torch",), cuda=True, warmup=0)
    e = res["deeptracking"]
    assert e["parameters"] == BASELINE_PARAMETER_COUNTS["deeptracking"] == _fresh_parameters("deeptracking")
    assert e["paper_parameters"] == 950_000 and not e["skipped"]
    assert e["variants"]["torch/fp32"]["ms"] > 0 and e["variants"]["torch/bf16"]["ms"] > 0, e["errors"]
    for k in ("cuda/fp32", "cuda/fp16"):
        assert (k in e["variants"] and e["variants"][k]["ms"] > 0) or k in e["errors"], (k, e)
    names = [v[0] for v in model_variants(sampling=True, engines=("torch", "openvino"), cuda=False)[0]]
    assert names[:2] == ["torch/fp32", "torch/bf16"] and not any(n.startswith("cuda") for n in names)
    with pytest.raises(ValueError, match="unknown model type"):
        bench_models(1, types=["nope"])


def test_unknown_what_is_an_error(capsys):
    from sogmp_ros.cli.main import main
    assert main(["bench", "--what", "mapping,predictoin"]) == 2
    assert "unknown --what predictoin" in capsys.readouterr().err


def test_precisions_default_to_what_the_cpu_runs_natively_and_bad_ones_are_one_line_errors(capsys, monkeypatch):
    import sogmp_ros.core.pipeline as pipeline
    from sogmp_ros.cli.bench import alternating_rounds, bench_precisions
    from sogmp_ros.cli.main import main
    monkeypatch.setattr(pipeline, "native_bf16", lambda device: False)     # an AVX2-only CPU
    assert bench_precisions("auto") == ("fp32",)
    monkeypatch.setattr(pipeline, "native_bf16", lambda device: True)      # AMX
    assert bench_precisions("auto") == ("fp32", "bf16")
    assert bench_precisions("bf16") == ("fp32", "bf16")                   # fp32 always: the ratios' reference
    assert main(["bench", "--what", "prediction", "--precisions", "fp32,fp8"]) == 2
    assert "--precisions: unknown fp8" in capsys.readouterr().err
    calls = []
    times = alternating_rounds({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 3, warmup=1,
                               progress="test")
    assert calls == ["a", "b"] + ["a", "b"] * 3 and [len(t) for t in times.values()] == [3, 3]
    assert "test" in capsys.readouterr().err                               # the bar went to stderr
