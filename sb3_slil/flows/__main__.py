"""``python -m sb3_slil.flows``: train a flow on demonstrations, evaluate it on held-out states, show it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sb3_slil.common.cli import (
    ArgumentParser,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
)
from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows.presets import VARIANTS


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m sb3_slil.flows", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="fit a flow to demonstrations: a task's bundled ones, or your own file "
                                         "(--demonstrations) for any env")
    train.add_argument("--env", required=True, help="env id, e.g. Walker2d-v4 or Pendulum-v1")
    train.add_argument("--demonstrations", type=Path, default=None,
                       help="a demonstration .npz (python -m sb3_slil.experts record) or a folder written by "
                            "imitation.data.serialize.save (default: the task's bundled training demonstrations)")
    train.add_argument("--variant", choices=VARIANTS, default="dcnf",
                       help="the flow's settings (sb3_slil.flows.presets); the options below override them")
    train.add_argument("--n-trajectories", type=positive_int, default=None,
                       help="first N bundled trajectories (all)")
    train.add_argument("--out", type=Path, required=True,
                       help="flow zip to write; until it is written the fit checkpoints to OUT.fit-checkpoint.pt, "
                            "and the same command run again resumes from there")
    train.add_argument("--iterations", type=positive_int, default=2000, help="L, training iterations")
    train.add_argument("--batch-size", type=positive_int, default=512)
    train.add_argument("--learning-rate", type=positive_float, default=1e-3)
    train.add_argument("--hidden", type=positive_int, nargs="+", default=None,
                       help="hidden widths of the ODE network (the variant's: dcnf 256)")
    train.add_argument("--sigma-start", type=non_negative_float, default=None,
                       help="σ_1 in standardized units (the variant's: dcnf 0.5)")
    train.add_argument("--steps", type=positive_int, default=None,
                       help="RK4 steps per solve (the variant's solver: dcnf 4 RK4 steps)")
    train.add_argument("--divergence", choices=["exact", "hutchinson"], default=None,
                       help="trace in training (the variant's: dcnf exact)")
    train.add_argument("--seed", type=non_negative_int, default=0)
    train.add_argument("--no-progress", action="store_true")

    evaluate = sub.add_parser("evaluate", help="test log-likelihood and latent EMD on held-out expert states")
    evaluate.add_argument("path", type=Path)
    evaluate.add_argument("--env", required=True)
    evaluate.add_argument("--n-test", type=positive_int, default=50,
                          help="held-out trajectories (regenerated from a task's bundled expert, cached)")
    evaluate.add_argument("--demonstrations", type=Path, default=None,
                          help="held-out demonstrations of your own (.npz or an imitation folder) instead; needed "
                               "for an env other than the paper's tasks")
    evaluate.add_argument("--emd-points", type=positive_int, default=2000)
    evaluate.add_argument("--allow-other-env", action="store_true",
                          help="evaluate a flow made for another task on this one's states")

    info = sub.add_parser("info", help="print a flow zip's metadata")
    info.add_argument("path", type=Path)
    return parser


def _demonstrations(args, split: str, n):
    """``--demonstrations`` (checked against ``--env``'s spaces and env id), else the task's bundled ``split``."""
    import gymnasium as gym

    from sb3_slil.common.spaces import check_state_space
    from sb3_slil.experts.demonstrations import load_demonstrations, resolve_demonstrations

    if args.demonstrations is None:
        from sb3_slil.tasks import TASKS

        if args.env not in TASKS:
            raise SLILInputError(f"{args.env} is not one of the paper's tasks, so no demonstrations ship for it: "
                                 f"pass --demonstrations (a .npz from `python -m sb3_slil.experts record`, or a "
                                 f"folder written by imitation.data.serialize.save)")
        return load_demonstrations(args.env, split, n)
    try:
        env = gym.make(args.env)
    except Exception as exc:  # gymnasium's NameNotFound, missing dependencies
        raise SLILInputError(f"--env {args.env}: cannot make it ({type(exc).__name__}: {exc})") from None
    spaces = env.observation_space, env.action_space
    env.close()
    check_state_space(spaces[0], args.env)
    return resolve_demonstrations(args.demonstrations, args.env, *spaces, n=n,
                                  allow_other_env=getattr(args, "allow_other_env", False))


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return run_command(lambda: _run(args))


def _run(args) -> None:
    if args.command == "train":
        from sb3_slil.flows.cnf import SolverConfig
        from sb3_slil.flows.dcnf import DCNF
        from sb3_slil.flows.fitted import check_enough_states
        from sb3_slil.metrics import trajectory_groups, trajectory_states

        trajectories = _demonstrations(args, "train", args.n_trajectories)
        states = trajectory_states(trajectories, include_last=True)
        if args.demonstrations is not None:
            check_enough_states(len(states), states.shape[1], f"{args.demonstrations} ({len(trajectories)} "
                                                              f"trajectories)")
        flow = DCNF(states.shape[1], variant=args.variant, hidden_dims=args.hidden,
                    sigma_start=args.sigma_start,
                    solver=None if args.steps is None else SolverConfig("rk4", n_steps=args.steps),
                    train_divergence=args.divergence, seed=args.seed, env_id=args.env)
        flow.extra_metadata = {"n_trajectories": len(trajectories)}
        flow.fit(states, n_iterations=args.iterations, batch_size=args.batch_size,
                 learning_rate=args.learning_rate, progress_bar=not args.no_progress,
                 groups=trajectory_groups(trajectories, include_last=True),
                 checkpoint_path=args.out.with_name(args.out.name + ".fit-checkpoint.pt"))
        flow.save(args.out)
        print(f"{flow} -> {args.out} (best held-out log-likelihood "
              f"{flow.training_summary['best_val_log_prob']:.3f})")
    elif args.command == "evaluate":
        from sb3_slil.common.env_ids import check_same_env
        from sb3_slil.flows.dcnf import DCNF
        from sb3_slil.metrics import evaluate_flow, trajectory_states

        flow = DCNF.load(args.path)
        check_same_env(flow.env_id, args.env, f"flow {args.path}", args.allow_other_env,
                       override="--allow-other-env")
        test = _demonstrations(args, "test", None if args.demonstrations is not None else args.n_test)
        states = trajectory_states(test, include_last=True)
        if states.shape[1] != flow.dim:
            raise SLILInputError(f"{args.path}: flow is for {flow.dim}-dimensional states, {args.env} has "
                                 f"{states.shape[1]}")
        result = evaluate_flow(flow, states, args.emd_points,
                               metrics=("test_log_prob", "latent_w1_sum", "latent_emd"))
        print(json.dumps({"env_id": args.env, "test_trajectories": len(test), "test_states": len(states),
                          "test_log_likelihood": result["test_log_prob"], "latent_w1_sum": result["latent_w1_sum"],
                          "latent_emd": result["latent_emd"], "emd_points": args.emd_points}, indent=2))
    else:
        from sb3_slil.flows.serialization import read_flow_file

        metadata, tensors = read_flow_file(args.path)
        metadata["n_parameters"] = int(sum(t.numel() for k, t in tensors.items() if k.startswith("net.")))
        print(json.dumps(metadata, indent=2))


if __name__ == "__main__":
    sys.exit(main())
