"""`sogmp train`: train SOGMP / SOGMP++ / SOGMP_NEMC on dataset directories (resumable)."""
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
    p.add_argument("--model", default="sogmp", choices=["sogmp", "sogmp++", "sogmp_nemc"])
    p.add_argument("--out", required=True, help="training checkpoint path (CKPT); CKPT_best.ckpt keeps the best")
    p.add_argument("--resume", action="store_true", help="continue exactly from --out if it exists")
    p.add_argument("--export", default=None, help="after training write the shipped fp16 model (+ .json card)")
    p.add_argument("--init", default=None, metavar="MODEL.pt",
                   help="warm start from a shipped model's weights (fresh optimizer, step 0); "
                        "use another --seed to draw a new data order")
    p.add_argument("--skip", action="store_true",
                   help="add the full-resolution skip head to the network (ours; --init may be a model without one)")
    p.add_argument("--epochs", type=int, default=1)
    p.add_argument("--steps", type=int, default=0, help="stop after this many steps in total (0: epochs decide)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--lr-final", type=float, default=None,
                   help="cosine-decay the lr to this value at the last step (default: constant lr)")
    p.add_argument("--decay-start", type=int, default=0, help="step at which the cosine decay begins")
    p.add_argument("--weight-decay", type=float, default=1e-3)
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16", "fp16"])
    p.add_argument("--device", default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-every", type=int, default=500)
    p.add_argument("--val-windows", type=int, default=512)
    p.add_argument("--ckpt-every", type=int, default=200)
    p.add_argument("--train-split", default="train", choices=["train", "all"])
    p.add_argument("--stride", type=int, default=1, help="window stride within an episode")
    p.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: default)")
    p.add_argument("--log-dir", default=None, help="TensorBoard + CSV logs (default: CKPT_logs/)")
    p.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    import torch

    from ..core.models import ModelLoadError
    from ..learn.train import Trainer, TrainConfig
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = TrainConfig(model_type=args.model, data=list(args.data), weights=args.weight, val=args.val, out=args.out,
                      batch_size=args.batch_size, lr=args.lr, lr_final=args.lr_final,
                      decay_start=args.decay_start, weight_decay=args.weight_decay, epochs=args.epochs,
                      max_steps=args.steps, precision=args.precision, device=args.device, seed=args.seed,
                      val_every=args.val_every, val_windows=args.val_windows, ckpt_every=args.ckpt_every,
                      train_split=args.train_split, stride=args.stride, log_dir=args.log_dir,
                      init=args.init, skip=args.skip)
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
