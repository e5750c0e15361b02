"""PPO in JAX/Flax/optax by scheme (CleanRL's or Brax's, joshua/train/ppo/schemes/), the whole update jitted
and sharded over all devices."""

from joshua.train.ppo.gae import compute_gae
from joshua.train.ppo.networks import ActorCritic, Normalizer
from joshua.train.ppo.update import PPOSettings, TrainState, init_train_state, make_mesh, make_update

__all__ = [
    "ActorCritic",
    "Normalizer",
    "PPOSettings",
    "TrainState",
    "compute_gae",
    "init_train_state",
    "make_mesh",
    "make_update",
]
