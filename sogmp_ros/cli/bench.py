"""`sogmp bench`: speed figures, each measured against its reference in the same run.

- ``mapping``: the vectorised mapper g() vs a straightforward per-window, per-scan loop with traced
  beams (``map_logodds_reference``), for one 10 x 1080 window and for a batch of windows.
- ``prediction``: the node's job (8 samples, horizon 6, mapping included) for SOGMP and SOGMP++:
  the authors' algorithm (samples batched, window re-run every step), the per-sample loop, and the
  fast exact rollout on every engine (torch eager and compiled, onnxruntime, openvino) at fp32 and
  bf16 (``--precisions``; by default bf16 only where the CPU runs it natively), alternating in rounds,
  with a progress bar on stderr; ratios at the same precision and against fp32.
- ``training``: windows/s of a full training step (input pipeline, forward, loss, backward, Adam),
  fp32 vs bf16 autocast, batch 16, SOGMP and SOGMP++.
- ``models``: the paper's Table 1 ("Inference Speed and Model Size"): per model type (SOGMP, SOGMP++,
  SOGMP_NEMC, the distilled student, the baselines ConvLSTM, PhyDNet, DeepTracking) its parameter count
  (of the built model, next to the paper's figure) and the FPS of one next-grid prediction (horizon 1,
  one sample, batch 1) on torch fp32 / bf16, openvino fp32 / bf16 (sampling models) and, with a GPU,
  torch cuda fp32 / fp16; random seeded weights; a markdown table is printed after the JSON.
- ``node``: the live predictor node over DDS fed a bag at its recorded timing (the shipped demo
  bag by default): latency, compute time and publish rate for SOGMP / SOGMP++ in fp32, bf16 and
  bf16 with compiled gates (``sogmp_ros/tools/node_bench.py``).
"""
from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

from ..core.mapping import map_logodds, map_logodds_reference
from ..core.models.baselines import BASELINE_TYPES
from ..core.models.sogmp import MODEL_TYPES
from ..core.models.student import STUDENT_TYPES
from ..core.motion import compensate
from ..core.scan import HOKUYO_UTM30LX

# `--what models`: every model type of the package, in Table 1's order (ours, then the baselines)
MODELS_BENCH_TYPES = MODEL_TYPES + STUDENT_TYPES + BASELINE_TYPES


def add_arguments(p):
    p.add_argument("--what", default="mapping,prediction",
                   help="comma list: mapping, scanmatch (pose_source scan-match, per frame), prediction, cuda (the prediction job on the GPU only), training, models, node, soak")
    p.add_argument("--model-types", default=None,
                   help="models: comma list of model types (default: all, " + ", ".join(MODELS_BENCH_TYPES) + ")")
    p.add_argument("--bag", default=None, help="node: bag to play into the node (default: the shipped demo bag)")
    p.add_argument("--scan-topic", default="/velodyne_2dscan", help="node: scan topic in --bag")
    p.add_argument("--odom-topic", default="/jackal_velocity_controller/odom", help="node: odometry topic in --bag")
    p.add_argument("--loops", type=int, default=2, help="node: times the bag is played per configuration")
    p.add_argument("--repeats", type=int, default=20, help="timed repetitions per figure (median reported)")
    p.add_argument("--precisions", default="auto",
                   help="prediction: CPU precisions, a comma list of fp32, bf16; auto (default): fp32, plus bf16 "
                        "where the CPU runs it natively (AMX / AVX-512 BF16; emulated it is ~5x slower)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch default)")
    p.add_argument("--out", default=None, help="directory to write bench.json into")
    s = p.add_argument_group("soak (--what soak): one node, a looping bag, minutes of wall time")
    s.add_argument("--minutes", type=float, default=20.0, help="soak: wall-clock minutes")
    s.add_argument("--scan-repeat", type=int, default=1, help="soak: send every scan k times 1/(10k) s apart (4: a 40 Hz lidar)")
    s.add_argument("--model-type", default="sogmp++", help="soak: the node's model_type")
    s.add_argument("--model", default="", help="soak: the node's model_path (empty: packaged)")
    s.add_argument("--precision", default="fp32", help="soak: the node's precision")
    s.add_argument("--compile", action="store_true", help="soak: the node's compile parameter")
    s.add_argument("--samples", type=int, default=8, help="soak: the node's num_samples")


def timeit(fn, repeats: int, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` in milliseconds."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


BENCH_WHATS = ("mapping", "scanmatch", "prediction", "cuda", "training", "models", "node", "soak")


def alternating_rounds(jobs: dict, repeats: int, warmup: int = 1, errors: dict | None = None,
                       progress: str | None = None) -> dict:
    """{name: fn} -> {name: [ms per round]}: ``warmup`` untimed calls of each, then ``repeats`` rounds that
    time every job once, in turn (this VM's speed drifts within a minute; ratios are taken per round).
    With ``errors`` (a dict), a job that raises is dropped and its error recorded there instead.
    ``progress``: a label for a tqdm bar on stderr over the warm-up and the rounds (one tick per call)."""
    bar = None
    if progress is not None:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs) * (warmup + repeats), desc=progress, unit="call", file=sys.stderr, leave=False)
    tick = bar.update if bar is not None else (lambda n=1: None)
    def failed(k, e):
        if errors is None:
            raise e
        errors[k] = " ".join(f"{type(e).__name__}: {e}".split())[:300]
    times = {}
    for k, fn in jobs.items():
        try:
            for _ in range(warmup):
                fn()
                tick()
            times[k] = []
        except Exception as e:  # noqa: BLE001 - one job's failure is reported, the rest run
            failed(k, e)
    for _ in range(repeats):
        for k in list(times):
            try:
                t0 = time.perf_counter()
                jobs[k]()
                times[k].append((time.perf_counter() - t0) * 1e3)
                tick()
            except Exception as e:  # noqa: BLE001
                failed(k, e)
                del times[k]
    if bar is not None:
        bar.close()
    return times


def bench_precisions(spec: str = "auto") -> tuple[str, ...]:
    """``--precisions``: "auto" -> fp32, plus bf16 where the CPU runs it natively (AMX / AVX-512 BF16;
    emulated bf16 on an AVX2-only CPU is ~5x slower than fp32 and would make the prediction bench take
    hours); else a comma list of fp32 / bf16. fp32 is always included (every ratio has an fp32 column)."""
    from ..core.pipeline import native_bf16
    if spec == "auto":
        return ("fp32", "bf16") if native_bf16("cpu") else ("fp32",)
    names = [x.strip() for x in spec.split(",") if x.strip()]
    bad = [x for x in names if x not in ("fp32", "bf16")]
    if bad or not names:
        raise ValueError(f"--precisions: unknown {', '.join(bad) or repr(spec)}; expected auto or a list of fp32, bf16")
    return tuple(dict.fromkeys(["fp32"] + names))


def synthetic_window(batch: int, seed: int = 0):
    """A robot driving an arc past walls and moving discs: ranges [B, 10, 1080], poses, velocities."""
    g = torch.Generator().manual_seed(seed)
    L = HOKUYO_UTM30LX
    T = 10
    k = torch.arange(T, dtype=torch.float32)
    poses = torch.stack([0.06 * k, 0.01 * k, 0.02 * k], -1).expand(batch, T, 3).clone()
    poses[..., :2] += torch.randn(batch, 1, 2, generator=g)
    ang = L.angles()[None, None] + poses[..., 2:3]
    dx, dy = torch.cos(ang), torch.sin(ang)
    r = torch.full((batch, T, L.num_beams), float("inf"))
    for wall_y in (-2.5, 2.7):   # two corridor walls y = const
        t = (wall_y - poses[..., 1:2]) / dy
        r = torch.where((t > 0) & (dy.abs() > 1e-6), torch.minimum(r, t), r)
    centres = torch.rand(batch, 1, 6, 2, generator=g) * torch.tensor([5.0, 4.0]) + torch.tensor([1.0, -2.0])
    centres = centres + 0.08 * k.view(1, T, 1, 1)
    ox = poses[..., None, 0:1] - centres[..., 0:1]          # [B,T,6,1]
    oy = poses[..., None, 1:2] - centres[..., 1:2]
    b = ox * dx[:, :, None] + oy * dy[:, :, None]           # [B,T,6,N]
    disc = b * b - (ox * ox + oy * oy - 0.25 ** 2)
    t = -b - torch.sqrt(disc.clamp_min(0))
    t = torch.where((disc > 0) & (t > 0), t, torch.full_like(t, float("inf"))).amin(2)
    r = torch.minimum(r, t)
    r = torch.where(r < L.range_max, r + 0.01 * torch.randn(r.shape, generator=g), torch.full_like(r, float("inf")))
    vel = torch.tensor([0.6, 0.2]).expand(batch, T, 2).clone()
    return r, poses, vel


def bench_training(repeats: int, batch: int = 16) -> dict:
    """Windows/s of one full training step as ``Trainer.train_step`` does it (the shared input
    pipeline, forward, BCE + KL, backward, Adam) for SOGMP and SOGMP++, fp32 vs bf16 autocast,
    channels-last, alternating in rounds; synthetic windows instead of a dataset (same shapes)."""
    from ..core.models import SOGMP, ModelConfig, loss_fn
    from ..core.pipeline import Predictor, autocast_context
    L = HOKUYO_UTM30LX
    r, p, v = synthetic_window(batch)
    out = {}
    for mtype in ("sogmp", "sogmp++"):
        steps = {}
        for precision in ("fp32", "bf16"):
            torch.manual_seed(0)
            model = SOGMP(ModelConfig(model_type=mtype)).to(memory_format=torch.channels_last)
            pred = Predictor(model, precision="fp32")                   # data path in fp32, as the trainer
            opt = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-3)

            def step(model=model, pred=pred, opt=opt, precision=precision):
                obs = pred.observe(r, L, p, v, horizon=1)
                target = obs.grids[:, -1]                               # any binary grid of the right shape
                model.train()
                with autocast_context(torch.device("cpu"), precision):
                    logits, mu, logvar = model(obs.grids, obs.local_map, return_logits=True)
                loss, _, _ = loss_fn(logits, target, mu, logvar, 0.01, from_logits=True)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            steps[precision] = step
        for fn in steps.values():
            fn()
        times = {k: [] for k in steps}
        for _ in range(repeats):
            for k, fn in steps.items():
                t0 = time.perf_counter()
                fn()
                times[k].append(time.perf_counter() - t0)
        out[mtype] = {k: {"windows_per_s": round(batch / statistics.median(ts), 2)} for k, ts in times.items()}
        out[mtype]["bf16_speedup"] = round(statistics.median(a / b for a, b in zip(times["fp32"], times["bf16"])), 2)
    out["batch"], out["rounds"] = batch, repeats
    return out


def bench_mapping(repeats: int) -> dict:
    L = HOKUYO_UTM30LX
    res = {}
    for batch in (1, 32):
        r, p, v = synthetic_window(batch)
        comp = compensate(r, L, p, v, horizon=6, dt=0.1)
        fast = timeit(lambda: map_logodds(compensate(r, L, p, v, horizon=6, dt=0.1), L), repeats)
        reps = max(1, min(3, repeats)) if batch > 1 else max(2, repeats // 4)
        ref = timeit(lambda: map_logodds_reference(comp, L), reps, warmup=1)
        res[f"batch{batch}"] = {"vectorised_ms": round(fast, 3), "reference_loop_ms": round(ref, 2),
                                "speedup": round(ref / fast, 1), "per_window_vectorised_ms": round(fast / batch, 3)}
    return res


def bench_scanmatch(repeats: int, frames: int = 30) -> dict:
    """``pose_source: scan-match`` (core/scanmatch.py): ms per frame of ``ScanOdometry.update``, the median over
    ``repeats`` runs of ``frames`` frames of a robot turning at 0.8 rad/s in the simulated office, per lidar."""
    import numpy as np

    from ..core.scan import ScanLayout
    from ..core.scanmatch import ScanOdometry
    from ..core.se2 import compose
    from ..sim.lidar import scan
    from ..sim.profiles import sensor
    from ..sim.world import make_scenario
    world = make_scenario("office")
    seg = world.lidar_segments
    start = np.array([*world.sample_free(np.random.default_rng(0), 1, 1.0)[0], 0.3])
    poses = [start]
    for _ in range(frames - 1):
        poses.append(compose(poses[-1], np.array([0.05, 0.0, 0.08])))
    res = {}
    for name in ("hokuyo-urg-04lx", "hokuyo-utm-30lx", "velodyne-vlp16-2d"):
        lidar = sensor(name)
        L = ScanLayout.from_fields(lidar.angle_min, lidar.angle_increment, lidar.num_beams, lidar.range_min,
                                   lidar.range_max)
        rng = np.random.default_rng(1)
        rs = [scan(lidar, p, seg, rng=rng) for p in poses]

        def run(rs=rs, L=L):
            so = ScanOdometry()
            for r, p in zip(rs, poses):
                so.update(r, L, p)
        res[name] = {"beams": lidar.num_beams, "ms_per_frame": round(timeit(run, repeats, warmup=1) / frames, 2)}
    return res


def bench_prediction(repeats: int, engines=("torch", "onnxruntime", "openvino"), precisions=("fp32", "bf16"),
                     progress: bool = False) -> dict:
    """The node's job (compensation, grids, mapping, 8 samples x horizon 6) for SOGMP and SOGMP++.

    Variants, each timed once per round, rounds alternating the variants (this VM's speed drifts by
    tens of percent within a minute); each ratio is the median over rounds of two times measured in
    the same round:

    - ``authors <precision>``: the authors' algorithm as their code runs it (the S samples as one
      batch, the ConvLSTM re-run over the whole window at every step; ``Predictor.rollout_authors``);
    - ``per-sample <precision>``: the same, one sample at a time (``rollout_naive``);
    - ``fast <engine>/<precision>``: the exact fast rollout (``Predictor.rollout``) on each engine:
      torch eager, torch with the gate arithmetic compiled (``compiled``), onnxruntime, openvino (the
      graph engines run the whole rollout as one fused graph);
    - ``fast per-step <engine>/<precision>``: the same on the three per-step graphs (one call per
      ConvLSTM step, encode and decode: what the graph engines did before the fused graph);
    - ``fast skip-head <engine>/<precision>`` (SOGMP++ only): the fast rollout of the network with the
      full-resolution skip head (``ModelConfig.skip``, the shipped model's network) on torch and openvino;
    - ``student <engine>/<precision>`` (SOGMP++ only): the distilled one-pass student
      (core/models/student.py) doing the same job: not exact, it predicts the mean and std directly.

    ``vs_authors_same_precision`` compares with ``authors`` at the variant's own precision (the
    like-with-like figure); ``vs_authors_fp32`` with the fp32 authors' run. ``precisions``: the CPU
    precisions to run (fp32 first, always); ``progress``: tqdm bars on stderr."""
    import copy

    from ..core.engines import EngineError
    from ..core.models import SOGMP, ModelConfig, SOGMPStudent
    from ..core.pipeline import Predictor
    L = HOKUYO_UTM30LX
    r, p, v = synthetic_window(1)
    out = {"errors": {}}
    for mtype in ("sogmp", "sogmp++"):
        torch.manual_seed(0)
        model = SOGMP(ModelConfig(model_type=mtype))
        preds, compile_s = {}, {}
        for precision in precisions:
            preds[f"torch/{precision}"] = Predictor(model, precision=precision, device="cpu")
            t0 = time.perf_counter()
            pc = Predictor(copy.deepcopy(model), precision=precision, device="cpu", compile=True)
            compile_s[precision] = round(time.perf_counter() - t0, 1)
            if pc.compiled:
                preds[f"compiled/{precision}"] = pc
            else:
                out["errors"]["compile"] = pc.compile_error
        for engine, engine_precisions in (("onnxruntime", ("fp32",)), ("openvino", ("fp32", "bf16"))):
            if engine not in engines:
                continue
            for precision in (x for x in engine_precisions if x in precisions):
                try:
                    preds[f"{engine}/{precision}"] = Predictor(copy.deepcopy(model), precision=precision,
                                                               device="cpu", engine=engine)
                    stepwise = Predictor(copy.deepcopy(model), precision=precision, device="cpu", engine=engine)
                    stepwise.engine.fused = False          # the three per-step graphs, one call per step
                    preds[f"per-step {engine}/{precision}"] = stepwise
                except EngineError as e:
                    out["errors"][engine] = str(e)

        students = {}
        if mtype == "sogmp++":
            torch.manual_seed(0)
            student = SOGMPStudent()
            skip = SOGMP(ModelConfig(model_type=mtype, skip=True))
            for precision in precisions:
                preds[f"skip-head torch/{precision}"] = Predictor(skip, precision=precision, device="cpu")
                if "openvino" in engines:
                    try:
                        preds[f"skip-head openvino/{precision}"] = Predictor(copy.deepcopy(skip), precision=precision,
                                                                             device="cpu", engine="openvino")
                    except EngineError as e:
                        out["errors"]["openvino"] = str(e)
                students[f"torch/{precision}"] = Predictor(student, precision=precision, device="cpu")
                sc = Predictor(copy.deepcopy(student), precision=precision, device="cpu", compile=True)
                if sc.compiled:
                    students[f"compiled/{precision}"] = sc

        def job(pr, how):
            return lambda: pr.predict(r, L, p, v, horizon=6, num_samples=8,
                                      generator=torch.Generator().manual_seed(0), naive=how)
        jobs = {}
        for precision in precisions:
            jobs[f"authors {precision}"] = job(preds[f"torch/{precision}"], "authors")
            jobs[f"per-sample {precision}"] = job(preds[f"torch/{precision}"], True)
        jobs.update({f"fast {k}": job(pr, False) for k, pr in preds.items()})
        jobs.update({f"student {k}": job(pr, False) for k, pr in students.items()})
        times = alternating_rounds(jobs, repeats, warmup=1,             # warm-up: oneDNN primitives, caches
                                   progress=f"bench prediction {mtype}" if progress else None)
        res = {}
        for k, ts in times.items():
            prec = k.rsplit("/", 1)[-1] if "/" in k else k.split()[-1]
            same, fp32 = times[f"authors {prec}"], times["authors fp32"]
            res[k] = {"ms": round(statistics.median(ts), 1),
                      "vs_authors_same_precision": round(statistics.median(b / t for b, t in zip(same, ts)), 2),
                      "vs_authors_fp32": round(statistics.median(b / t for b, t in zip(fp32, ts)), 2)}
        res["compile_s"] = compile_s
        out[mtype] = res
    out["rounds"] = repeats
    out["precisions"] = list(precisions)
    out["job"] = "one window: compensation + grids (+ local map for SOGMP++) + 8 samples x 6 steps"
    return out


def bench_prediction_cuda(repeats: int, device: str = "cuda") -> dict:
    """The node's job of :func:`bench_prediction` on a GPU: the authors' algorithm and the exact fast
    rollout with torch on ``device`` at fp32 and fp16 (autocast), and the student at fp16, rounds
    alternating, a ``torch.cuda.synchronize`` after each call; ratios against the authors' algorithm at
    the same precision on the same GPU (issue 12's GPU target: the fast fp16 job under 20 ms)."""
    from ..core.models import SOGMP, ModelConfig, SOGMPStudent
    from ..core.pipeline import Predictor
    L = HOKUYO_UTM30LX
    r, p, v = synthetic_window(1)
    out = {"device": torch.cuda.get_device_name(torch.device(device))}
    for mtype in ("sogmp", "sogmp++"):
        torch.manual_seed(0)
        preds = {f"{precision}": Predictor(SOGMP(ModelConfig(model_type=mtype)), precision=precision, device=device)
                 for precision in ("fp32", "fp16")}
        jobs = {}
        for precision, pr in preds.items():
            for name, how in ((f"authors {precision}", "authors"), (f"fast {precision}", False)):
                def fn(pr=pr, how=how):
                    pr.predict(r, L, p, v, horizon=6, num_samples=8, generator=torch.Generator().manual_seed(0),
                               naive=how)
                    torch.cuda.synchronize()
                jobs[name] = fn
        if mtype == "sogmp++":
            torch.manual_seed(0)
            st = Predictor(SOGMPStudent(), precision="fp16", device=device)

            def student(st=st):
                st.predict(r, L, p, v, horizon=6, num_samples=8)
                torch.cuda.synchronize()
            jobs["student fp16"] = student
        times = alternating_rounds(jobs, repeats, warmup=2)
        res = {}
        for k, ts in times.items():
            same = times[f"authors {k.split()[-1]}"]
            res[k] = {"ms": round(statistics.median(ts), 2),
                      "vs_authors_same_precision": round(statistics.median(b / t for b, t in zip(same, ts)), 2)}
        out[mtype] = res
    out["rounds"] = repeats
    return out


def paper_parameters(model_type: str) -> int | None:
    """The parameter count the SOGMP paper's Table 1 quotes for ``model_type`` (SOGMP 8.84M, SOGMP++
    8.85M, the baselines'), None for the types it does not list (SOGMP_NEMC, our student)."""
    from ..core.models import PAPER_BASELINE_PARAMETERS, PAPER_PARAMETERS
    n = {**PAPER_PARAMETERS, **PAPER_BASELINE_PARAMETERS}.get(model_type)
    return None if n is None else int(round(n))


def build_bench_model(model_type: str, seed: int = 0):
    """A fresh network of ``model_type`` at its default config with seeded random weights."""
    from ..core.models import build_model
    torch.manual_seed(seed)
    return build_model({"model_type": model_type})


def model_variants(sampling: bool, engines=("torch", "openvino"), cuda: bool | None = None):
    """The variants ``bench_models`` times for one model -> ([(name, engine, device, precision)],
    {name: why skipped}). ``cuda`` None: when torch sees a GPU."""
    import importlib.util
    variants, skipped = [], {}
    if "torch" in engines:
        variants += [("torch/fp32", "torch", "cpu", "fp32"), ("torch/bf16", "torch", "cpu", "bf16")]
    if sampling and "openvino" in engines:
        missing = [m for m in ("onnx", "openvino") if importlib.util.find_spec(m) is None]
        for precision in ("fp32", "bf16"):
            if missing:
                skipped[f"openvino/{precision}"] = f"not installed: {', '.join(missing)}"
            else:
                variants.append((f"openvino/{precision}", "openvino", "cpu", precision))
    cuda = torch.cuda.is_available() if cuda is None else cuda
    for precision in ("fp32", "fp16"):
        if "torch" in engines and cuda:
            variants.append((f"cuda/{precision}", "torch", "cuda", precision))
        elif "torch" in engines:
            skipped[f"cuda/{precision}"] = "no CUDA device"
    return variants, skipped


def _fmt_count(n) -> str:
    return "-" if n is None else f"{n / 1e6:.2f}M"


def models_table(res: dict) -> str:
    """The markdown table of ``bench_models``' result: model, parameters, paper parameters, FPS per variant."""
    types = [t for t in res.get("types", []) if t in res]
    cols = []
    for t in types:
        for k in list(res[t]["variants"]) + list(res[t]["errors"]) + list(res[t]["skipped"]):
            if k not in cols:
                cols.append(k)
    lines = ["| model | parameters | paper (Table 1) | " + " | ".join(f"FPS {c}" for c in cols) + " |",
             "|---|---:|---:|" + "---:|" * len(cols)]
    for t in types:
        e = res[t]
        cells = []
        for c in cols:
            if c in e["variants"]:
                cells.append(f"{e['variants'][c]['fps']:.1f}")
            else:
                cells.append("error" if c in e["errors"] else "-")
        counts = f"{e['parameters']:,} ({_fmt_count(e['parameters'])}) | {_fmt_count(e['paper_parameters'])}"
        lines.append(f"| {t} | {counts} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def bench_models(repeats: int, types=None, engines=("torch", "openvino"), cuda: bool | None = None,
                 warmup: int = 2) -> dict:
    """Table 1 of the paper: per model type, its parameter count and the inference speed of one
    prediction of the next grid (horizon 1, one sample, batch 1) from one observed window of 10 frames.

    The timed part is the network's: the ``Predictor``'s rollout call (``rollout`` for the sampling
    models: the window's ConvLSTM pass, encode, one draw, decode; ``rollout_stats`` for the deterministic
    student and baselines) on an observation built once beforehand (compensation, grids and SOGMP++'s
    local map are not timed). FPS = 1000 / median ms. Random weights, seeded (speed does not depend on
    them). Variants (``model_variants``): torch fp32 / bf16 autocast on the CPU; openvino fp32 / bf16 (its
    fused rollout graph) for the sampling models when onnx and openvino are installed; torch fp32 /
    fp16 autocast on CUDA when there is a GPU. Per model, the variants are timed once per round, rounds
    alternating them, after ``warmup`` untimed calls each (the graph engines compile on the first: with
    ``warmup=0`` that lands in the first timed round).
    A variant that fails to build or run goes into the model's ``errors``; one not run here, with the
    reason, into ``skipped``."""
    import copy

    from ..core.models import num_parameters
    from ..core.pipeline import Predictor
    L = HOKUYO_UTM30LX
    types = tuple(MODELS_BENCH_TYPES if types is None else types)
    unknown = [t for t in types if t not in MODELS_BENCH_TYPES]
    if unknown:
        raise ValueError(f"unknown model type(s) {unknown}; expected some of {MODELS_BENCH_TYPES}")
    r, p, v = synthetic_window(1)
    out = {}
    for mtype in types:
        model = build_bench_model(mtype)
        sampling = not getattr(model, "deterministic_stats", False)
        entry = {"parameters": num_parameters(model), "paper_parameters": paper_parameters(mtype),
                 "variants": {}, "errors": {}}
        variants, entry["skipped"] = model_variants(sampling, engines, cuda)
        jobs = {}
        for name, engine, device, precision in variants:
            try:
                net = model if (engine, device) == ("torch", "cpu") else copy.deepcopy(model)
                pred = Predictor(net, precision=precision, device=device, engine=engine)
                obs = pred.observe(r, L, p, v, horizon=1)
                sync = torch.cuda.synchronize if pred.device.type == "cuda" else (lambda: None)
                if sampling:
                    eps = pred.draw_noise(1, 1, 1, torch.Generator().manual_seed(0))

                    def fn(pred=pred, obs=obs, eps=eps, sync=sync):
                        pred.rollout(obs, 1, 1, eps=eps)
                        sync()
                else:
                    def fn(pred=pred, obs=obs, sync=sync):
                        pred.rollout_stats(obs, 1, 1)
                        sync()
                jobs[name] = fn
            except Exception as e:  # noqa: BLE001 - one variant's failure is reported, the rest run
                entry["errors"][name] = " ".join(f"{type(e).__name__}: {e}".split())[:300]
        times = alternating_rounds(jobs, repeats, warmup, errors=entry["errors"])
        for k in times:
            ms = statistics.median(times[k])
            entry["variants"][k] = {"ms": round(ms, 2), "fps": round(1e3 / ms, 2)}
        out[mtype] = entry
    out["types"] = list(types)
    out["rounds"] = repeats
    out["threads"] = torch.get_num_threads()
    out["job"] = ("one prediction of the next grid (horizon 1, 1 sample, batch 1) from a 10-frame window: the "
                  "Predictor's rollout call on an observation built beforehand; fps = 1000 / median ms")
    out["table"] = models_table(out)
    return out


def run(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    what = [w.strip() for w in args.what.split(",") if w.strip()]
    unknown = [w for w in what if w not in BENCH_WHATS]
    if unknown:
        print(f"sogmp bench: unknown --what {', '.join(unknown)}; expected some of {', '.join(BENCH_WHATS)}",
              file=sys.stderr)
        return 2
    try:
        precisions = bench_precisions(args.precisions)
    except ValueError as e:
        print(f"sogmp bench: {e}", file=sys.stderr)
        return 2
    report = {"machine": {"cpu": platform.processor() or platform.machine(), "torch": torch.__version__,
                          "threads": torch.get_num_threads()}}
    if "mapping" in what:
        report["mapping"] = bench_mapping(args.repeats)
    if "scanmatch" in what:
        report["scanmatch"] = bench_scanmatch(max(3, args.repeats // 4))
    if "prediction" in what:
        report["prediction"] = bench_prediction(max(3, args.repeats // 2), precisions=precisions, progress=True)
    if ("prediction" in what or "cuda" in what) and torch.cuda.is_available():
        report["prediction_cuda"] = bench_prediction_cuda(max(3, args.repeats // 2))   # the same job on the GPU
    if "training" in what:
        report["training"] = bench_training(max(3, args.repeats // 2))
    if "models" in what:
        types = None if not args.model_types else [t.strip() for t in args.model_types.split(",") if t.strip()]
        unknown = [t for t in types or () if t not in MODELS_BENCH_TYPES]
        if unknown:
            print(f"sogmp bench: unknown --model-types {', '.join(unknown)}; expected some of "
                  f"{', '.join(MODELS_BENCH_TYPES)}", file=sys.stderr)
            return 2
        report["models"] = bench_models(args.repeats, types=types)
    if "node" in what:
        from ..paths import demo_bag
        from ..tools.node_bench import bench_node
        bag = args.bag or demo_bag()
        if bag is None:
            print("sogmp bench: no --bag given and the demo bag data/demo_jackal.bag is missing", file=sys.stderr)
            return 2
        report["node"] = [bench_node(bag, args.scan_topic, args.odom_topic, model_type=m, precision=prec,
                                     compile=comp, loops=args.loops, engine=eng)
                          for m in ("sogmp", "sogmp++")
                          for prec, comp, eng in (("fp32", False, "torch"), ("bf16", False, "torch"),
                                                  ("bf16", True, "torch"), ("fp32", False, "auto"),
                                                  ("bf16", False, "auto"))]
        report["node_bag"] = str(bag)
    if "soak" in what:
        from ..paths import demo_bag
        from ..tools.soak import soak_node
        bag = args.bag or demo_bag()
        if bag is None:
            print("sogmp bench: no --bag given and the demo bag data/demo_jackal.bag is missing", file=sys.stderr)
            return 2
        report["soak"] = soak_node(bag, args.scan_topic, args.odom_topic, minutes=args.minutes,
                                   scan_repeat=args.scan_repeat,
                                   params={"model_type": args.model_type, "model_path": args.model,
                                           "precision": args.precision, "compile": args.compile,
                                           "num_samples": args.samples, "horizon": 6})
    text = json.dumps(report, indent=2)
    print(text)
    if "models" in report:                    # Table 1 as markdown, after the JSON (also in bench.json)
        print("\n" + report["models"]["table"])
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "bench.json").write_text(text + "\n")
        if "models" in report:
            (Path(args.out) / "models.md").write_text(report["models"]["table"] + "\n")
    return 0
