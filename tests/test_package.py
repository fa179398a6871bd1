import subprocess
import sys

import pytest

import sb3_slil


@pytest.mark.parametrize("name", sorted(sb3_slil._LAZY))
def test_public_names_are_importable_from_the_package(name):
    module = __import__(sb3_slil._LAZY[name], fromlist=[name])
    assert getattr(sb3_slil, name) is getattr(module, name)
    assert name in sb3_slil.__all__


def test_vec_reward_wrapper_is_exported_as_the_readme_says():
    from sb3_slil import VecDCNFRewardWrapper
    from sb3_slil.wrappers import VecDCNFRewardWrapper as original

    assert VecDCNFRewardWrapper is original


def test_importing_the_package_stays_light():
    """gymnasium imports sb3_slil.tasks (and so sb3_slil) on every start: no torch there."""
    code = "import sys, sb3_slil; print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
