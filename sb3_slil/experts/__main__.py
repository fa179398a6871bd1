"""``python -m sb3_slil.experts``: train experts, record demonstrations, measure expert and random returns.

``record`` and ``stats`` take any env and your own expert too: ``--expert ZIP --algo ALGO`` names an SB3 model zip
(RL-Zoo's ``logs/sac/Pendulum-v1_1/Pendulum-v1.zip``, or any ``model.save``).  A zip saved by Stable-Baselines3
itself can only be read by unpickling it, which runs whatever code it carries: that needs ``--unsafe-pickle``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sb3_slil.common.cli import ArgumentParser, non_negative_int, positive_int, run_command
from sb3_slil.experts.storage import SB3_ALGOS


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m sb3_slil.experts", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train a paper task's expert with RL-Zoo's hyperparameters for its "
                                         "algorithm (TRPO; SAC for Humanoid-v4), resumable; for your own env "
                                         "train with RL-Zoo and `record --expert ZIP`")
    train.add_argument("--env", required=True, help="task id, e.g. Walker2d-v4 or sb3_slil/Reacher4-v0")
    train.add_argument("--timesteps", type=positive_int, default=None,
                       help="per-mode budget (default: the task's)")
    train.add_argument("--seed", type=non_negative_int, default=0)
    train.add_argument("--out", type=Path, default=None, help="expert folder (default: bundled package data)")
    train.add_argument("--run-dir", type=Path, default=None, help="checkpoint folder (default: in the cache)")
    train.add_argument("--checkpoint-every", type=positive_int, default=50_000,
                       help="env steps between checkpoints")
    train.add_argument("--select", choices=("last", "best"), default=None,
                       help="which checkpoint to install: the last, or the one with the best mean return on 10 "
                            "evaluation episodes taken every --select-every env steps (as RL-Zoo's "
                            "best_model.zip); default: the task's (best for Hopper-v4, last otherwise)")
    train.add_argument("--select-every", type=positive_int, default=25_000,
                       help="env steps between the evaluations of --select best")
    train.add_argument("--mode", type=non_negative_int, action="append", default=None,
                       help="train only this mode index")
    train.add_argument("--no-progress", action="store_true")

    record = sub.add_parser("record", help="record expert demonstrations (npz, read back without pickle)",
                            description="Record the expert's deterministic episodes to an .npz that SLIL, every "
                                        "baseline and `python -m sb3_slil.flows train --demonstrations` read.")
    record.add_argument("--env", required=True, help="any gymnasium env id with Box observations")
    record.add_argument("--n-episodes", type=positive_int, required=True)
    record.add_argument("--seed", type=non_negative_int, default=0)
    _expert_arguments(record)
    record.add_argument("--out", type=Path, default=None,
                        help="output .npz (default: the bundled train split of a paper task; required otherwise)")

    stats = sub.add_parser("stats", help="expert and random-policy return over fresh episodes")
    stats.add_argument("--env", required=True)
    stats.add_argument("--n-episodes", type=positive_int, default=50)
    stats.add_argument("--seed", type=non_negative_int, default=1000)
    stats.add_argument("--save", action="store_true", help="write it as the bundled measurement")
    _expert_arguments(stats)
    stats.add_argument("--checkpoint", type=Path, default=None,
                       help="a training run's mode folder (its latest checkpoint) or one ckpt-* folder: measure "
                            "a run while it trains")
    return parser


def _expert_arguments(parser) -> None:
    parser.add_argument("--expert", type=Path, default=None,
                        help="an expert folder (expert.json), or your own SB3 model zip with --algo (default: the "
                             "task's bundled expert)")
    parser.add_argument("--algo", choices=SB3_ALGOS, default=None,
                        help="the algorithm that saved --expert ZIP, by RL-Zoo's name")
    parser.add_argument("--vecnormalize", type=Path, default=None,
                        help="the VecNormalize file the --expert ZIP trained behind (RL-Zoo's vecnormalize.pkl; "
                             "default: the one RL-Zoo saved beside the zip, if any); a pickle, so --unsafe-pickle")
    parser.add_argument("--unsafe-pickle", action="store_true",
                        help="UNSAFE: load an --expert that lacks sb3_slil's plain-JSON description (any zip "
                             "saved by Stable-Baselines3 or RL-Zoo itself, and its vecnormalize.pkl) with SB3's "
                             "pickled load, which runs any code it carries: only for files you trust")


def _load_expert(args):
    """The expert ``--expert`` names (None: the bundled one), loaded the safe way unless ``--unsafe-pickle``."""
    from sb3_slil.common.errors import SLILInputError
    from sb3_slil.common.safe_zip import MissingDescription
    from sb3_slil.experts.storage import load_expert, load_sb3_expert

    if args.expert is None:
        if args.algo or args.vecnormalize:
            raise SLILInputError("--algo and --vecnormalize describe an --expert ZIP: pass --expert too")
        return None
    if args.expert.is_dir():
        if args.algo or args.vecnormalize:
            raise SLILInputError(f"{args.expert}: an expert folder says its own algorithm and statistics: drop "
                                 f"--algo and --vecnormalize")
        try:  # the safe way unless asked otherwise: an expert folder from elsewhere may carry code
            return load_expert(args.expert, seed=args.seed, safe=not args.unsafe_pickle)
        except MissingDescription as exc:
            raise MissingDescription(exc.path, "rerun with --unsafe-pickle") from None
    if args.algo is None:
        raise SLILInputError(f"{args.expert}: say which algorithm saved this zip with --algo "
                             f"({', '.join(SB3_ALGOS)})")
    try:
        return load_sb3_expert(args.expert, args.algo, seed=args.seed, safe=not args.unsafe_pickle,
                               vecnormalize=args.vecnormalize)
    except MissingDescription as exc:
        raise MissingDescription(exc.path, "rerun with --unsafe-pickle") from None


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return run_command(lambda: _run(args))


def _run(args) -> None:
    if args.command == "train":
        from sb3_slil.common.errors import UnknownTaskError
        from sb3_slil.experts.training import train_expert
        from sb3_slil.tasks import TASKS

        if args.env not in TASKS:
            raise UnknownTaskError(f"unknown task {args.env!r}; `train` trains the paper's tasks' experts "
                                   f"({', '.join(TASKS)}); train your own with RL-Zoo (python -m rl_zoo3.train "
                                   f"--algo sac --env {args.env}) and record from it with `record --expert ZIP "
                                   f"--algo sac --unsafe-pickle`")
        out = train_expert(args.env, args.out, args.run_dir, args.timesteps, args.seed, args.checkpoint_every,
                           not args.no_progress, args.mode, args.select, args.select_every)
        print(f"expert for {args.env} in {out}")
    elif args.command == "record":
        from sb3_slil.experts.demonstrations import check_recordable, record_demonstrations

        check_recordable(args.env, args.expert is not None, args.out)
        expert = _load_expert(args)
        out = record_demonstrations(args.env, args.n_episodes, args.seed, args.out, expert=expert)
        print(f"{args.n_episodes} episodes of {args.env} in {out}")
    else:
        import json

        from sb3_slil.common.errors import SLILInputError
        from sb3_slil.experts.evaluation import measure_stats, save_stats

        if args.save and (args.expert or args.checkpoint):
            raise SLILInputError("--save writes the bundled expert's measurement, not with --expert or "
                                 "--checkpoint")
        if args.expert is not None and args.checkpoint is not None:
            raise SLILInputError("--expert and --checkpoint name two experts: pass one")
        expert = _load_expert(args)
        if args.checkpoint is not None:
            from sb3_slil.experts.training import checkpoint_expert

            expert = checkpoint_expert(args.env, args.checkpoint, seed=args.seed)
        result = measure_stats(args.env, args.n_episodes, args.seed, expert=expert)
        if args.save:
            save_stats(result)
        print(json.dumps(result, indent=2))


if __name__ == "__main__":
    sys.exit(main())
