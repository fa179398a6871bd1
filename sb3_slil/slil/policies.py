"""SLIL trains PPO's actor-critic policies unchanged; the names are SB3's, so ``"MlpPolicy"`` works."""

from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, MultiInputActorCriticPolicy

MlpPolicy = ActorCriticPolicy
CnnPolicy = ActorCriticCnnPolicy
MultiInputPolicy = MultiInputActorCriticPolicy

__all__ = ["MlpPolicy", "CnnPolicy", "MultiInputPolicy"]
