"""Edge policies (SB3 PPO models with their configuration) and saving/loading them.

On disk a policy set is a directory with ``policies.json`` (format ``autospec.policies``: per edge
the model file, the PPO configuration, the observed target point, the edge horizon, the task's
reward parameters, the training timesteps and seed) and one SB3 ``.zip`` per edge, named after
the edge. Every file is written atomically.
"""

from __future__ import annotations

import io
import json
import os
import weakref
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from envs.types import FloatArray
from refine.learn.ppo import ObsScaler, PPOConfig, set_threads, silenced
from refine.parallel.base import digest
from spectrl.atomic import atomic_path, atomic_write_text
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey

FORMAT = "autospec.policies"
VERSION = 1

#: a policy network's parameters by name, as plain arrays (a job that carries them pickles small)
Params = dict[str, NDArray[np.float32]]


def _plain(pol: Any) -> bool:
    """A policy whose ``predict`` is a forward pass and a clip (Box spaces, no squashing)."""
    return (
        isinstance(pol, ActorCriticPolicy)
        and isinstance(pol.observation_space, spaces.Box)
        and isinstance(pol.action_space, spaces.Box)
        and not pol.squash_output
    )


#: an activation module and the function it applies
ACTIVATIONS: dict[type, Callable[[torch.Tensor], torch.Tensor]] = {
    nn.Tanh: torch.tanh,
    nn.ReLU: torch.relu,
}
#: an actor's layers as (linear module, activation) by policy (None: not an MLP)
Layers = tuple[tuple[nn.Linear, Any], ...]
_LAYERS: weakref.WeakKeyDictionary[ActorCriticPolicy, Layers | None] = weakref.WeakKeyDictionary()


def _actor_layers(pol: ActorCriticPolicy) -> Layers | None:
    """The actor of a flat-observation MLP policy as its linear modules and activations (their
    parameters are read at each pass, whatever replaced them), or ``None`` for any other."""
    if pol not in _LAYERS:
        _LAYERS[pol] = _mlp(pol)
    return _LAYERS[pol]


def _mlp(pol: ActorCriticPolicy) -> Layers | None:
    net = getattr(pol.mlp_extractor, "policy_net", None)
    flat = type(pol.pi_features_extractor) is FlattenExtractor
    if not flat or len(pol.observation_space.shape or ()) != 1 or type(net) is not nn.Sequential:
        return None
    out: list[tuple[nn.Linear, Any]] = []
    for m in [*net, pol.action_net]:
        if type(m) is nn.Linear and m.bias is not None:
            out.append((m, None))
        elif type(m) in ACTIVATIONS and out and out[-1][1] is None:
            out[-1] = (out[-1][0], ACTIVATIONS[type(m)])
        else:
            return None
    return tuple(out)


def _actor_mean(pol: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """The actor's output: for an MLP, the same ``addmm`` and activation kernels as its
    modules run (``nn.Linear`` is ``addmm`` on a batch), bit for bit, without the module calls
    that cost most of a small batch's pass."""
    layers = _actor_layers(pol)
    if layers is None:
        features = BaseModel.extract_features(pol, obs, pol.pi_features_extractor)
        mean: torch.Tensor = pol.action_net(pol.mlp_extractor.forward_actor(features))
        return mean
    h = obs.float()
    for lin, f in layers:
        h = torch.addmm(lin.bias, h, lin.weight.t())
        h = h if f is None else f(h)
    return h


def _gaussian_action(
    pol: ActorCriticPolicy, obs: torch.Tensor, deterministic: bool
) -> torch.Tensor:
    """SB3's ``_predict`` for a diagonal Gaussian without building the distribution (its
    construction and checks were about a sixth of a long path's rollout): the mean, or
    ``Normal(mean, std).rsample()`` as torch draws it (one ``normal_`` of the batch's shape),
    the same numbers from the same generator."""
    mean = _actor_mean(pol, obs)
    if deterministic:
        return mean
    std = torch.ones_like(mean) * pol.log_std.exp()
    return mean + torch.empty(mean.shape, dtype=mean.dtype).normal_() * std


@dataclass(eq=False)
class EdgePolicy:
    """A trained policy for one edge. ``act`` takes a batch of observations."""

    edge: EdgeKey
    model: PPO
    config: PPOConfig
    target_point: FloatArray
    horizon: int
    task_params: dict[str, Any] = field(default_factory=dict)
    timesteps: int = 0
    seed: int = 0
    scaler: ObsScaler | None = None
    #: its latest estimate, by what it depends on (``Session``: a reused edge whose starts
    #: have not changed gets the same rollouts back instead of rolling them out again)
    estimates: dict[Any, Any] = field(default_factory=dict, repr=False)

    def act(self, obs: NDArray[np.float32], deterministic: bool = True) -> NDArray[np.float32]:
        x = obs if self.scaler is None else self.scaler(obs)
        pol = self.model.policy
        if not _plain(pol):
            action, _ = self.model.predict(x, deterministic=deterministic)
            return np.asarray(action, dtype=np.float32)
        # SB3's predict without its per-call switch of every module to eval mode and its
        # checks, which were most of the cost of a small batch; the same draws and clipping
        if pol.training:
            pol.set_training_mode(False)
        shape = pol.observation_space.shape or ()
        with torch.no_grad():
            t = torch.as_tensor(np.asarray(x, dtype=np.float32)).reshape(-1, *shape)
            if type(pol.action_dist) is DiagGaussianDistribution:
                a = _gaussian_action(pol, t, deterministic).numpy()
            else:
                a = pol._predict(t, deterministic=deterministic).numpy()
        box = cast(spaces.Box, pol.action_space)
        # np.clip's wrapper costs more than the clipping on a few rows; the same numbers
        out = np.minimum(np.maximum(a.reshape(-1, *(box.shape or ())), box.low), box.high)
        return np.asarray(out, dtype=np.float32)

    def meta(self) -> dict[str, Any]:
        return {
            "edge": list(self.edge),
            "config": self.config.to_json(),
            "target_point": [float(v) for v in self.target_point],
            "horizon": self.horizon,
            "task_params": dict(self.task_params),
            "timesteps": self.timesteps,
            "seed": self.seed,
            "scaler": None if self.scaler is None else self.scaler.to_json(),
        }

    def __getstate__(self) -> dict[str, Any]:
        # An SB3 model holds its training env (closures, simulators); a policy travels as the
        # model's own zip, so jobs can go to worker processes.
        # the estimates go along (DiRL's scope asks which are known, and a worker that has an
        # estimate's rollouts need not roll them out again), each with its factory's digest
        # in place of the factory, which stays here
        known = {
            k: (f if isinstance(f, str) else digest(f), ro) for k, (f, ro) in self.estimates.items()
        }
        state: dict[str, Any] = {**self.__dict__, "estimates": known}
        buf = io.BytesIO()
        self.model.save(buf, exclude=["env"])
        state["model"] = buf.getvalue()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        set_threads(state["config"].torch_threads)
        state = dict(state, model=silenced(PPO.load(io.BytesIO(state["model"]), device="cpu")))
        self.__dict__.update(state)


def warm_params(policy: EdgePolicy, reset_noise: bool = True) -> Params:
    """The parameters of ``policy``'s network, for another edge's training to start from. The
    action noise is reset to PPO's initial ``log_std`` (0): a trained edge's noise has narrowed
    to what its own task needed, and the next edge must explore its own."""
    out = {k: v.detach().cpu().numpy().copy() for k, v in policy.model.policy.state_dict().items()}
    if reset_noise and "log_std" in out:
        out["log_std"] = np.zeros_like(out["log_std"])
    return out


def load_params(model: PPO, params: Params) -> None:
    """Start ``model``'s network from ``params`` (a network of the same shape)."""
    own = model.policy.state_dict()
    shapes = {k: tuple(v.shape) for k, v in own.items()}
    given = {k: tuple(v.shape) for k, v in params.items()}
    if shapes != given:
        raise LearnError(f"cannot start a network of shapes {shapes} from parameters {given}")
    model.policy.load_state_dict({k: torch.as_tensor(v) for k, v in params.items()})


def edge_tag(edge: EdgeKey) -> str:
    """A file-system safe name of an edge (policy files, TensorBoard sub-runs)."""
    name = f"{edge[0]}-to-{edge[1]}"
    return "".join(c if c.isalnum() or c in "-_~." else "_" for c in name)


def policy_file(edge: EdgeKey) -> str:
    """The file name of ``edge``'s model: its name, and a checksum of the exact vertex names
    (two edges whose names differ only in characters a file name cannot hold differ here)."""
    crc = zlib.crc32(json.dumps(list(edge)).encode())
    return f"{edge_tag(edge)}.{crc:08x}.zip"


def save_policies(
    directory: str | os.PathLike[str],
    policies: Mapping[EdgeKey, EdgePolicy],
    link: Mapping[EdgeKey, Path] | None = None,
) -> Path:
    """Write ``policies`` into ``directory`` (created if needed); returns the index file. Each
    model's file is named after its edge (:func:`policy_file`), so an index can never point at
    another edge's model. ``link``: files already holding some of these models (a previous
    checkpoint's), hard-linked instead of written again."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    entries = []
    for edge, pol in sorted(policies.items()):
        fname = policy_file(edge)
        old = (link or {}).get(edge)
        if old is None or not _link(old, d / fname):
            buf = io.BytesIO()
            pol.model.save(buf)
            with atomic_path(d / fname) as tmp:
                tmp.write_bytes(buf.getvalue())
        entries.append({"file": fname, **pol.meta(), "edge": list(edge)})
    index = d / "policies.json"
    atomic_write_text(
        index,
        json.dumps({"format": FORMAT, "version": VERSION, "policies": entries}, indent=1) + "\n",
    )
    return index


def _link(src: Path, dst: Path) -> bool:
    try:
        if dst.exists():
            dst.unlink()
        os.link(src, dst)
        return True
    except OSError:  # no hard links here (another file system): write the file instead
        return False


def load_policies(directory: str | os.PathLike[str]) -> dict[EdgeKey, EdgePolicy]:
    d = Path(directory)
    index = d / "policies.json"
    try:
        doc = json.loads(index.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise LearnError(f"cannot read {index}: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise LearnError(f"{index}: not an {FORMAT} v{VERSION} file")
    out: dict[EdgeKey, EdgePolicy] = {}
    for k, e in enumerate(doc.get("policies", [])):
        try:
            edge = (str(e["edge"][0]), str(e["edge"][1]))
            if e["file"] != policy_file(edge):
                raise ValueError(f"its file {e['file']!r} is not {edge}'s ({policy_file(edge)!r})")
            config = PPOConfig.from_json(e["config"])
            set_threads(config.torch_threads)
            model = silenced(PPO.load(d / str(e["file"]), device="cpu"))
            out[edge] = EdgePolicy(
                edge,
                model,
                config,
                np.asarray(e["target_point"], np.float64),
                int(e["horizon"]),
                {
                    str(a): (b if isinstance(b, str) else float(b))
                    for a, b in e["task_params"].items()
                },
                int(e["timesteps"]),
                int(e["seed"]),
                None if e.get("scaler") is None else ObsScaler.from_json(e["scaler"]),
            )
        except (KeyError, TypeError, IndexError, ValueError, OSError) as exc:
            raise LearnError(f"{index}: policies[{k}] is malformed: {exc}") from exc
    return out
