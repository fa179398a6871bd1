from sb3_slil.slil.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_slil.slil.slil import SLIL

__all__ = ["SLIL", "MlpPolicy", "CnnPolicy", "MultiInputPolicy"]
