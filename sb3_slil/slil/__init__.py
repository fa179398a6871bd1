from sb3_slil.slil.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_slil.slil.slil import ABLATIONS, SLIL

__all__ = ["SLIL", "ABLATIONS", "MlpPolicy", "CnnPolicy", "MultiInputPolicy"]
