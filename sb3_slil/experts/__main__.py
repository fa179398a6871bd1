"""``python -m sb3_slil.experts``: train experts, record demonstrations, measure expert and random returns."""

from __future__ import annotations

import sys
from pathlib import Path

from sb3_slil.common.cli import ArgumentParser, non_negative_int, positive_int, run_command


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m sb3_slil.experts", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train a task's expert with RL-Zoo's hyperparameters for its algorithm "
                                         "(TRPO; SAC for Humanoid-v4), resumable")
    train.add_argument("--env", required=True, help="task id, e.g. Walker2d-v4 or sb3_slil/Reacher4-v0")
    train.add_argument("--timesteps", type=positive_int, default=None,
                       help="per-mode budget (default: the task's)")
    train.add_argument("--seed", type=non_negative_int, default=0)
    train.add_argument("--out", type=Path, default=None, help="expert folder (default: bundled package data)")
    train.add_argument("--run-dir", type=Path, default=None, help="checkpoint folder (default: in the cache)")
    train.add_argument("--checkpoint-every", type=positive_int, default=50_000,
                       help="env steps between checkpoints")
    train.add_argument("--mode", type=non_negative_int, action="append", default=None,
                       help="train only this mode index")
    train.add_argument("--no-progress", action="store_true")

    record = sub.add_parser("record", help="record expert demonstrations (npz, read back without pickle)")
    record.add_argument("--env", required=True)
    record.add_argument("--n-episodes", type=positive_int, required=True)
    record.add_argument("--seed", type=non_negative_int, default=0)
    record.add_argument("--expert", type=Path, default=None, help="expert folder (default: bundled)")
    record.add_argument("--out", type=Path, default=None, help="output .npz (default: bundled train split)")
    record.add_argument("--unsafe-pickle", action="store_true",
                        help="UNSAFE: load --expert zips that lack sb3_slil's plain-JSON description with SB3's "
                             "pickled load, which runs any code they carry (only for files you trust)")

    stats = sub.add_parser("stats", help="expert and random-policy return over fresh episodes")
    stats.add_argument("--env", required=True)
    stats.add_argument("--n-episodes", type=positive_int, default=50)
    stats.add_argument("--seed", type=non_negative_int, default=1000)
    stats.add_argument("--save", action="store_true", help="write it as the bundled measurement")
    source = stats.add_mutually_exclusive_group()
    source.add_argument("--expert", type=Path, default=None, help="expert folder (default: bundled)")
    source.add_argument("--checkpoint", type=Path, default=None,
                        help="a training run's mode folder (its latest checkpoint) or one ckpt-* folder: measure "
                             "a run while it trains")
    return parser


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return run_command(lambda: _run(args))


def _run(args) -> None:
    if args.command == "train":
        from sb3_slil.experts.training import train_expert

        out = train_expert(args.env, args.out, args.run_dir, args.timesteps, args.seed, args.checkpoint_every,
                           not args.no_progress, args.mode)
        print(f"expert for {args.env} in {out}")
    elif args.command == "record":
        from sb3_slil.common.safe_zip import MissingDescription
        from sb3_slil.experts.demonstrations import record_demonstrations
        from sb3_slil.experts.storage import load_expert

        expert = None
        if args.expert is not None:
            try:  # the safe way unless asked otherwise: an expert folder from elsewhere may carry code
                expert = load_expert(args.expert, seed=args.seed, safe=not args.unsafe_pickle)
            except MissingDescription as exc:
                raise MissingDescription(exc.path, "rerun with --unsafe-pickle") from None
        out = record_demonstrations(args.env, args.n_episodes, args.seed, args.out, expert=expert)
        print(f"{args.n_episodes} episodes of {args.env} in {out}")
    else:
        import json

        from sb3_slil.common.errors import SLILInputError
        from sb3_slil.experts.evaluation import measure_stats, save_stats

        if args.save and (args.expert or args.checkpoint):
            raise SLILInputError("--save writes the bundled expert's measurement, not with --expert or "
                                 "--checkpoint")
        expert = None
        if args.expert is not None:
            from sb3_slil.experts.storage import load_expert

            expert = load_expert(args.expert, seed=args.seed)
        elif args.checkpoint is not None:
            from sb3_slil.experts.training import checkpoint_expert

            expert = checkpoint_expert(args.env, args.checkpoint, seed=args.seed)
        result = measure_stats(args.env, args.n_episodes, args.seed, expert=expert)
        if args.save:
            save_stats(result)
        print(json.dumps(result, indent=2))


if __name__ == "__main__":
    sys.exit(main())
