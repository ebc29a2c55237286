"""PPO configurations (SB3) for edge policies, and torch thread control."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from spectrl.errors import LearnError


@dataclass(frozen=True)
class PPOConfig:
    """SB3 PPO settings plus how many batched envs collect the samples.

    A PPO update collects ``n_steps * num_envs`` transitions, then runs ``n_epochs`` passes of
    minibatches of ``batch_size``. ``scale_obs``: map the observation box affinely onto
    ``[-1, 1]`` before the network (the rooms observation spans ``[0, 28]`` etc.; raw inputs of
    that size slowed learning several-fold in our runs).
    """

    name: str = "custom"
    num_envs: int = 1
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: tuple[int, ...] = (64, 64)
    torch_threads: int = 1
    scale_obs: bool = True

    def __post_init__(self) -> None:
        for key in ("num_envs", "n_steps", "batch_size", "n_epochs", "torch_threads"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise LearnError(f"PPOConfig.{key} must be an integer >= 1, got {v!r}")
        if self.n_steps * self.num_envs < 2:
            raise LearnError(
                "PPO needs n_steps * num_envs >= 2 samples per update, got "
                f"{self.n_steps * self.num_envs}"
            )
        if not 0.0 < self.gamma <= 1.0:
            raise LearnError(f"PPOConfig.gamma must be in (0, 1], got {self.gamma}")
        object.__setattr__(self, "net_arch", tuple(int(h) for h in self.net_arch))

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> PPOConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(doc) - known
        if unknown:
            raise LearnError(f"unknown PPO settings {sorted(unknown)}")
        kw = dict(doc)
        if "net_arch" in kw:
            kw["net_arch"] = tuple(kw["net_arch"])
        return cls(**kw)

    def replace(self, **changes: Any) -> PPOConfig:
        return dataclasses.replace(self, **changes)


#: The AutoSpec paper's settings: 2x64 MLP, lr 3e-4, n_steps 2048, batch 64, 10 epochs, γ 0.99,
#: one environment.
PAPER = PPOConfig(name="paper")
#: Batched settings (the default): 32 numpy-batched envs, 1024 samples per update (32 steps per
#: env), minibatches of 512, 8 epochs, lr 1e-3. More, smaller updates than FAST16 buy both the
#: speed (>= 10x the paper's steps/s) and the success per sample (benchmarks/learn_speed.py).
FAST = PPOConfig(
    name="fast", num_envs=32, n_steps=32, batch_size=512, n_epochs=8, learning_rate=1e-3
)

#: The previous default: 16 envs, 2048 samples per update, minibatches of 256, 10 epochs.
FAST16 = PPOConfig(
    name="fast16", num_envs=16, n_steps=128, batch_size=256, n_epochs=10, learning_rate=3e-4
)

#: 32 envs, 2048 samples per update, minibatches of 512, 8 epochs, lr 1e-3.
FAST32 = PPOConfig(
    name="fast32", num_envs=32, n_steps=64, batch_size=512, n_epochs=8, learning_rate=1e-3
)

#: The fastest measured (~20x the paper): 64 envs x 8 steps, one minibatch of 512, 4 epochs.
#: Learns ``init -> R02`` within 8k steps but fails ``init -> R20`` at 40k (its deterministic
#: policy keeps swinging), so not the default.
FAST64 = PPOConfig(
    name="fast64", num_envs=64, n_steps=8, batch_size=512, n_epochs=4, learning_rate=1e-3
)

CONFIGS: dict[str, PPOConfig] = {
    "paper": PAPER,
    "fast": FAST,
    "fast16": FAST16,
    "fast32": FAST32,
    "fast64": FAST64,
}


def get_config(config: str | PPOConfig) -> PPOConfig:
    if isinstance(config, PPOConfig):
        return config
    try:
        return CONFIGS[config]
    except KeyError:
        raise LearnError(
            f"unknown PPO configuration {config!r}; known: {sorted(CONFIGS)}"
        ) from None


def set_threads(n: int) -> None:
    """Set torch's intra-op threads (one per process is 20-60x faster on small shared CPUs)."""
    if n < 1:
        raise LearnError(f"torch threads must be >= 1, got {n}")
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


#: Adam's multi-tensor step does the per-tensor loop's arithmetic bit for bit (tests/test_learn.py)
#: in half its time on a small MLP's dozen tensors; PyTorch picks it by default on GPUs only.
#: ``eps`` is SB3's own, which it sets only when given no optimizer arguments.
OPTIMIZER_KWARGS: dict[str, Any] = {"foreach": True, "eps": 1e-5}


def make_ppo(venv: VecEnv, config: PPOConfig, seed: int) -> PPO:
    set_threads(config.torch_threads)
    # Checking every Normal's arguments changes no number and cost a few percent of a run
    # (SB3 builds two distributions per update and per rollout step).
    torch.distributions.Distribution.set_default_validate_args(False)
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        policy_kwargs={
            "net_arch": list(config.net_arch),
            "optimizer_kwargs": dict(OPTIMIZER_KWARGS),
        },
        seed=seed,
        device="cpu",
        verbose=0,
    )
    return silenced(model)


def silenced(model: PPO) -> PPO:
    """``model`` with a logger that writes nothing: without a logger of its own, every
    ``learn()`` call makes an empty ``/tmp/SB3-<time>`` directory."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


class ObsScaler:
    """Fixed affine map of a box observation space onto ``[-1, 1]`` (finite bounds only; other
    coordinates pass unchanged)."""

    def __init__(self, low: NDArray[np.float32], high: NDArray[np.float32]) -> None:
        lo = np.asarray(low, dtype=np.float64).reshape(-1)
        hi = np.asarray(high, dtype=np.float64).reshape(-1)
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        self.low = lo
        self.high = hi
        self.scale = np.where(ok, 2.0 / np.where(ok, hi - lo, 1.0), 1.0)
        self.shift = np.where(ok, -1.0 - lo * self.scale, 0.0)

    @classmethod
    def for_space(cls, space: gym.spaces.Space[Any]) -> ObsScaler:
        if not isinstance(space, gym.spaces.Box):
            raise LearnError(f"observation scaling needs a Box space, got {space}")
        return cls(space.low, space.high)

    def __call__(self, obs: Any) -> NDArray[np.float32]:
        out: NDArray[np.float32] = (np.asarray(obs, np.float64) * self.scale + self.shift).astype(
            np.float32
        )
        return out

    def to_json(self) -> dict[str, list[float]]:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ObsScaler:
        return cls(np.asarray(doc["low"], np.float32), np.asarray(doc["high"], np.float32))


class ScaledVecEnv(VecEnvWrapper):
    """Applies an :class:`ObsScaler` to observations, terminal observations included."""

    def __init__(self, venv: VecEnv, scaler: ObsScaler) -> None:
        super().__init__(venv)
        self.scaler = scaler
        n = int(np.prod(venv.observation_space.shape or (1,)))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)

    def reset(self) -> Any:
        return self.scaler(self.venv.reset())

    def step_wait(self) -> Any:
        obs, rew, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.scaler(info["terminal_observation"])
        return self.scaler(obs), rew, done, infos
