"""`sogmp train`: train SOGMP / SOGMP++ / SOGMP_NEMC or the paper's baselines (ConvLSTM, PhyDNet,
DeepTracking) on dataset directories (resumable), or distil a SOGMP++ into the one-pass student
(``--model sogmp_student --teacher MODEL.pt``, learn/distill.py)."""
from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(p):
    p.add_argument("--data", nargs="+", action="extend", required=True,
                   help="dataset directories or collections (their train split); repeat to add more")
    p.add_argument("--weight", type=float, nargs="+", action="extend", default=None,
                   help="sampling weight of each --data entry, in order (default: by size); e.g. "
                        "--data sim --weight 3 --data mine --weight 1 draws 1 window in 4 from mine")
    p.add_argument("--val", default=None, help="dataset directory whose val split validates (default: first --data)")
    p.add_argument("--model", default="sogmp",
                   choices=["sogmp", "sogmp++", "sogmp_nemc", "sogmp_student", "convlstm", "phydnet", "deeptracking"],
                   help="network; convlstm / phydnet / deeptracking: the paper's deterministic baselines "
                        "(core/models/baselines.py), trained on the same windows with the one-step BCE")
    p.add_argument("--out", required=True, help="training checkpoint path (CKPT); CKPT_best.ckpt keeps the best")
    p.add_argument("--resume", action="store_true", help="continue exactly from --out if it exists")
    p.add_argument("--export", default=None, help="after training write the shipped fp16 model (+ .json card)")
    p.add_argument("--init", default=None, metavar="MODEL.pt",
                   help="warm start from a shipped model's weights (fresh optimizer, step 0); "
                        "use another --seed to draw a new data order")
    p.add_argument("--skip", action="store_true",
                   help="add the full-resolution skip head to the network (ours; --init may be a model without one)")
    p.add_argument("--skip-last", action="store_true",
                   help="the skip head also reads the newest input frame (ours; implies --skip; --init may be a "
                        "model without it: the new input starts at zero weight)")
    p.add_argument("--skip-context", type=int, default=0, metavar="R",
                   help="give the skip head a dilated context branch of R channels, a 15 x 15 cell view (ours; "
                        "implies --skip; --init may be a model without it: the branch starts at zero)")
    p.add_argument("--lean", type=int, default=0, metavar="R",
                   help="add a lean head of R channels whose logits go to the published map only, never into the "
                        "rollout's fed-back frames (ours; --init may be a model without one: it starts at zero); "
                        "with --train-only lean. it learns on a frozen network")
    p.add_argument("--publisher", action="store_true",
                   help="add a second VAE over the same ConvLSTM state whose map is published while the first's is "
                        "fed back (ours; --init may be a model without one: it starts as a copy of its VAE); it trains "
                        "with --train-only pub. only (the rest of the network frozen), as does any later training "
                        "of such a model")
    p.add_argument("--train-only", nargs="+", action="extend", default=None, metavar="PREFIX",
                   help="train only the parameters whose names start with PREFIX (repeatable), e.g. skip.context. "
                        "for a new context branch on a trained network; the rest stays frozen")
    p.add_argument("--ssim-weight", type=float, default=0.0,
                   help="add W x (1 - SSIM) per window to the loss (ours; sharper maps; default 0: the paper's loss)")
    p.add_argument("--gap-weight", type=float, default=0.0, metavar="W",
                   help="count the BCE of free cells between two occupied ones 1 + W times (ours; fewer objects "
                        "merged by blur, for OSPA; default 0: the paper's loss)")
    p.add_argument("--gap-near", choices=("all", "off-map"), default="all",
                   help="which gap cells --gap-weight weighs: all, or off-map (sogmp++: only those next to an "
                        "occupied cell that the local static map m does not explain, i.e. people, not mapped walls)")
    p.add_argument("--object-weight", type=float, default=0.0, metavar="W",
                   help="count the BCE of the cells of small isolated objects (at most 3 occupied cells within 3 "
                        "cells of each: a person's leg) 1 + W times (ours; fewer objects lost by blur, for OSPA; default "
                        "0: the paper's loss)")
    p.add_argument("--object-near", choices=("all", "off-map", "off-map-free"), default="all",
                   help="which small objects --object-weight weighs: all, off-map (sogmp++: only those the "
                        "local static map m does not explain) or off-map-free (of those, only the ones on cells "
                        "the inputs saw free more often than hit: people, not structure coming into view)")
    p.add_argument("--ssim-spare-objects", action="store_true",
                   help="leave out of the --ssim-weight term every 11x11 window that holds a cell --object-weight "
                        "weighs (its --object-near set), so that the two terms do not pull against each other on "
                        "the same objects (ours; needs both terms)")
    p.add_argument("--map-weight", type=float, default=0.0, metavar="W",
                   help="sogmp++: count the BCE of the occupied target cells that the local static map m holds 1 + W "
                        "times (ours; the model leans towards calling mapped structure occupied, which WMSE rewards; "
                        "default 0: the paper's loss)")
    p.add_argument("--rollout-steps", type=int, default=1, metavar="K",
                   help="SOGMP: train K-step rollouts, each step fed the model's own prediction, loss averaged over "
                        "the steps (ours; default 1: the paper's one-step teacher-forced training)")
    p.add_argument("--epochs", type=int, default=None,
                   help="passes over the training windows (default: 1, or as many as --steps needs)")
    p.add_argument("--steps", type=int, default=0,
                   help="stop after this many steps in total, over as many epochs as that takes (0: epochs decide); "
                        "with --epochs too, whichever ends first")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--lr-final", type=float, default=None,
                   help="cosine-decay the lr to this value at the last step (default: constant lr)")
    p.add_argument("--decay-start", type=int, default=0, help="step at which the cosine decay begins")
    p.add_argument("--weight-decay", type=float, default=1e-3)
    p.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16", "fp16"],
                   help="autocast precision: auto (default) = bf16 where the device runs it natively (CUDA, a CPU with "
                        "AMX or AVX-512 BF16), else fp32; an AVX2-only CPU emulates bf16, about 5x slower per step")
    p.add_argument("--device", default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-every", type=int, default=500)
    p.add_argument("--val-windows", type=int, default=512)
    p.add_argument("--ckpt-every", type=int, default=200)
    p.add_argument("--time-limit", type=float, default=0.0, metavar="SEC",
                   help="stop cleanly at the first step after SEC seconds of training: checkpoint, then --export "
                        "(the card records the stop); for bounded sessions. 0: no limit")
    p.add_argument("--train-split", default="train", choices=["train", "all"])
    p.add_argument("--stride", type=int, default=1, help="window stride within an episode")
    p.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: default)")
    p.add_argument("--log-dir", default=None, help="TensorBoard + CSV logs (default: CKPT_logs/)")
    p.add_argument("--no-progress", action="store_true")
    d = p.add_argument_group("distillation (--model sogmp_student)")
    d.add_argument("--teacher", default=None, metavar="MODEL.pt", help="the SOGMP++ sampler to distil")
    d.add_argument("--teacher-samples", type=int, default=16, help="samples per teacher rollout (targets)")
    d.add_argument("--teacher-windows", type=int, default=1500, help="training windows with teacher targets")
    d.add_argument("--horizon", type=int, default=6, help="rollout steps distilled")
    d.add_argument("--std-weight", type=float, default=10.0, help="weight of the std term of the loss")
    d.add_argument("--teacher-cache", default=None, metavar="NPZ",
                   help="keep the teacher targets here and reuse them when nothing they depend on changed")
    d.add_argument("--student-fresh-cell", action="store_true",
                   help="start the student's ConvLSTM cell at random (default: the teacher's cell; --init "
                        "STUDENT.pt warm-starts the whole student instead)")


def run(args) -> int:
    import torch

    from ..core.models import ModelLoadError
    from ..learn.train import Trainer, TrainConfig
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.model == "sogmp_student":
        return _distill(args)
    cfg = TrainConfig(model_type=args.model, data=list(args.data), weights=args.weight, val=args.val, out=args.out,
                      batch_size=args.batch_size, lr=args.lr, lr_final=args.lr_final,
                      decay_start=args.decay_start, weight_decay=args.weight_decay, epochs=args.epochs,
                      max_steps=args.steps, precision=args.precision, device=args.device, seed=args.seed,
                      val_every=args.val_every, val_windows=args.val_windows, ckpt_every=args.ckpt_every,
                      train_split=args.train_split, stride=args.stride, log_dir=args.log_dir,
                      init=args.init, skip=args.skip, skip_last=args.skip_last, skip_context=args.skip_context,
                      lean=args.lean, publisher=args.publisher, train_only=tuple(args.train_only or ()),
                      ssim_weight=args.ssim_weight, gap_weight=args.gap_weight, gap_near=args.gap_near,
                      object_weight=args.object_weight, object_near=args.object_near,
                      ssim_spare_objects=args.ssim_spare_objects, map_weight=args.map_weight, time_limit=args.time_limit,
                      rollout_steps=args.rollout_steps)
    try:
        trainer = Trainer(cfg, progress=not args.no_progress)
    except (ValueError, OSError, ModelLoadError) as e:
        print(f"sogmp train: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    if args.resume and Path(args.out).exists():
        trainer.load(args.out)
        if trainer.rank == 0:
            print(f"resumed {args.out} at step {trainer.step} (epoch {trainer.epoch})", file=sys.stderr)
    trainer.fit()
    if args.export and trainer.rank == 0:
        path = trainer.export(args.export)
        print(f"exported {path} ({path.stat().st_size / 1e6:.1f} MB)")
    if trainer.world > 1:
        torch.distributed.destroy_process_group()
    return 0


def _distill(args) -> int:
    from ..core.models import ModelLoadError
    from ..data.dataset import DatasetError
    from ..learn.distill import DistillConfig, Distiller
    if not args.teacher:
        print("sogmp train: --model sogmp_student needs --teacher MODEL.pt (a SOGMP++ file)", file=sys.stderr)
        return 2
    out = args.export or args.out
    cfg = DistillConfig(teacher=args.teacher, data=list(args.data), weights=args.weight, val=args.val,
                        out=out, windows=args.teacher_windows, val_windows=args.val_windows,
                        teacher_samples=args.teacher_samples, horizon=args.horizon, steps=args.steps or 1000,
                        batch_size=args.batch_size, lr=args.lr, lr_final=args.lr_final if args.lr_final is not None else args.lr,
                        weight_decay=args.weight_decay, std_weight=args.std_weight, precision=args.precision,
                        device="cpu" if args.device == "auto" else args.device, seed=args.seed,
                        val_every=args.val_every, cache=args.teacher_cache, init=args.init,
                        init_cell=not args.student_fresh_cell)
    try:
        d = Distiller(cfg, progress=not args.no_progress)
        d.fit(log_csv=Path(args.log_dir) / "log.csv" if args.log_dir else Path(out).with_name(Path(out).stem + "_log.csv"))
    except (ValueError, OSError, ModelLoadError, DatasetError) as e:
        print(f"sogmp train: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    path = d.export(out)
    print(f"exported {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0
