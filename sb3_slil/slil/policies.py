"""SLIL trains PPO's actor-critic policies unchanged; the names are SB3's, so ``"MlpPolicy"`` works.
``"MixtureMlpPolicy"`` is the same MLP with a mixture-of-Gaussians action head (:mod:`sb3_slil.slil.mixture`)."""

from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, MultiInputActorCriticPolicy

from sb3_slil.slil.mixture import MixtureMlpPolicy

MlpPolicy = ActorCriticPolicy
CnnPolicy = ActorCriticCnnPolicy
MultiInputPolicy = MultiInputActorCriticPolicy

__all__ = ["MlpPolicy", "CnnPolicy", "MultiInputPolicy", "MixtureMlpPolicy"]
