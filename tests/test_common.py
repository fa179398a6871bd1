import os
import tempfile

import gymnasium as gym
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_slil.common.atomic import write_text_atomic
from sb3_slil.common.cli import run_command
from sb3_slil.common.env_ids import check_same_env, env_id_of
from sb3_slil.common.errors import SLILInputError


def _cli_main(module):
    if module == "flows":
        from sb3_slil.flows.__main__ import main
    else:
        from sb3_slil.experts.__main__ import main
    return main


@pytest.mark.parametrize("module, argv, message", [
    ("flows", ["train", "--env", "CartPole-v1", "--out", "x.zip", "--iterations", "0"],
     "argument --iterations: 0 is not positive"),
    ("flows", ["train", "--env", "CartPole-v1", "--out", "x.zip", "--iterations", "abc"],
     "argument --iterations: 'abc' is not a whole number"),
    ("flows", ["train", "--env", "CartPole-v1", "--out", "x.zip", "--learning-rate", "nan"],
     "argument --learning-rate: nan is not a finite number above 0"),
    ("flows", ["evaluate", "x.zip", "--env", "CartPole-v1", "--emd-points", "-5"],
     "argument --emd-points: -5 is not positive"),
    ("experts", ["stats", "--env", "Hopper-v4", "--n-episodes", "0"], "argument --n-episodes: 0 is not positive"),
    ("experts", ["record", "--env", "Hopper-v4", "--n-episodes", "2", "--seed", "-1"],
     "argument --seed: -1 is not non-negative"),
])
def test_cli_number_errors_are_one_line_and_fail(module, argv, message, capsys):
    """`--iterations 0` used to write an untrained flow and `stats --n-episodes 0` printed NaN JSON."""
    with pytest.raises(SystemExit) as exit_info:
        _cli_main(module)(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err


def test_run_command_turns_input_and_file_errors_into_one_line(capsys):
    def bad_input():
        raise SLILInputError("demo.npz: field 'obs' is wrong")

    def unwritable():
        raise PermissionError(13, "Permission denied", "/ro/flow.zip")

    assert run_command(bad_input) == 2 and capsys.readouterr().err == "error: demo.npz: field 'obs' is wrong\n"
    assert run_command(unwritable) == 1
    assert capsys.readouterr().err == "error: [Errno 13] Permission denied: '/ro/flow.zip'\n"


def test_check_same_env():
    check_same_env("Walker2d-v4", "Walker2d-v4", "flow f.zip")
    check_same_env(None, "Walker2d-v4", "demonstrations")  # nothing recorded: nothing to compare
    check_same_env("Walker2d-v4", None, "demonstrations")
    with pytest.raises(SLILInputError, match=r"^flow f.zip was made for HalfCheetah-v4, not Walker2d-v4 "
                                             r"\(allow_other_env=True uses it anyway\)$"):
        check_same_env("HalfCheetah-v4", "Walker2d-v4", "flow f.zip")
    with pytest.warns(UserWarning, match="made for HalfCheetah-v4, not Walker2d-v4"):
        check_same_env("HalfCheetah-v4", "Walker2d-v4", "flow f.zip", allow_other_env=True)


def test_env_id_of_strings_envs_and_vec_envs():
    env = gym.make("CartPole-v1")
    assert env_id_of("Hopper-v4") == "Hopper-v4"
    assert env_id_of(env) == "CartPole-v1"
    assert env_id_of(DummyVecEnv([lambda: gym.make("CartPole-v1")])) == "CartPole-v1"
    assert env_id_of(object()) is None


def test_failed_atomic_write_names_the_target_not_the_temporary_file(tmp_path, monkeypatch):
    target = tmp_path / "flow.zip"

    def refuse(*args, dir=None, **kwargs):
        raise PermissionError(13, "Permission denied", os.path.join(dir, ".flow.zip.abc123.tmp.zip"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError) as info:
        write_text_atomic(target, "x")
    assert info.value.filename == str(target) and ".tmp" not in str(info.value)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_saving_into_a_read_only_folder_names_the_target(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(PermissionError, match=str(folder / "out.txt")):
            write_text_atomic(folder / "out.txt", "x")
    finally:
        folder.chmod(0o755)
