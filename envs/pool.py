"""Copies of one Gymnasium environment, kept alive and stepped as a batch.

A third-party environment steps one copy at a time (a Python call each), and making a copy can
be slow (a MuJoCo maze compiles its model: about 0.1-0.2 s). An :class:`EnvPool` makes each copy
once and lends copies ("slots") to the vec envs of :mod:`envs.gym_replay`; a vec env returns its
slots when it closes, and the next one resets and reuses them. A batch call (``reset``,
``step``) takes any subset of slots -- the prefix replay steps only the copies still replaying
-- and returns stacked arrays: the policy features and the spec-space states of each copy, read
from its observation by a :data:`Observe` function where the copy lives.

With ``workers > 0`` the copies live in that many worker processes (fresh interpreters started
once; the recipe travels by cloudpickle, so closures work), each stepping its share of a batch
while the others step theirs: one message per worker per batch call, not per copy.
With ``workers = 0`` (the default) they live in this process.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np

from envs.errors import EnvError
from envs.types import BoolArray, FloatArray

#: one observation -> (policy features ``(obs_dim,)``, spec-space state ``(state_dim,)``)
Observe = Callable[[Any], tuple[FloatArray, FloatArray]]
#: ``set_state(env, state[, observation=features]) -> observation``: put a (just reset) copy into
#: the spec-space state; a setter with an ``observation`` parameter also gets the policy features
#: recorded when the state was visited (e.g. a maze ball's velocity), or None
SetState = Callable[..., Any]
#: a start to restore: the spec-space state and the features recorded there (or None)
Restore = tuple[FloatArray, FloatArray | None]
#: per copy of a batch: features, states, terminated, truncated, step infos
Batch = tuple[FloatArray, FloatArray, BoolArray, BoolArray, list[dict[str, Any]]]


@dataclass(frozen=True)
class EnvRecipe:
    """How to make a copy and read it: ``make_env()``, ``observe`` and the optional state
    setter."""

    make_env: Callable[[], gym.Env[Any, Any]]
    observe: Observe
    set_state: SetState | None = None
    #: whether ``set_state`` takes ``observation=``
    setter_observes: bool = False


class Copies:
    """The copies one process owns, indexed locally."""

    def __init__(self, recipe: EnvRecipe) -> None:
        self.recipe = recipe
        self.envs: list[gym.Env[Any, Any]] = []

    def grow(self, n: int) -> int:
        while len(self.envs) < n:
            self.envs.append(self.recipe.make_env())
        return len(self.envs)

    def _read(self, observations: list[Any]) -> tuple[FloatArray, FloatArray]:
        pairs = [self.recipe.observe(o) for o in observations]
        if not pairs:
            return np.zeros((0, 0)), np.zeros((0, 0))
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])

    def reset(
        self, items: Sequence[tuple[int, int | None, Restore | None]]
    ) -> tuple[FloatArray, FloatArray]:
        """Reset each ``(copy, seed, start)``; with a start, then restore it (``set_state``)."""
        obs = []
        r = self.recipe
        for i, seed, start in items:
            o, _ = self.envs[i].reset(seed=seed)
            if start is not None:
                if r.set_state is None:
                    raise EnvError("this environment has no state setter; it cannot restore")
                state = np.asarray(start[0], np.float64)
                if r.setter_observes:
                    o = r.set_state(self.envs[i], state, observation=start[1])
                else:
                    o = r.set_state(self.envs[i], state)
            obs.append(o)
        return self._read(obs)

    def step(self, items: Sequence[tuple[int, Any]]) -> Batch:
        obs, term, trunc, infos = [], [], [], []
        for i, action in items:
            o, _r, t, tr, info = self.envs[i].step(action)
            obs.append(o)
            term.append(bool(t))
            trunc.append(bool(tr))
            infos.append(dict(info))
        f, s = self._read(obs)
        return f, s, np.array(term, dtype=bool), np.array(trunc, dtype=bool), infos

    def call(self, i: int, name: str, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
        # Gymnasium 1.x wrappers forward no attributes; get_wrapper_attr searches the stack
        attr = self.envs[i].get_wrapper_attr(name)
        return attr(*args, **kwargs) if callable(attr) else attr

    def close(self) -> None:
        for env in self.envs:
            env.close()
        self.envs.clear()


def serve(fd: int) -> None:
    """A worker's loop (``python -c "from envs.pool import serve; serve(FD)"``): read the
    recipe, then answer batch calls on the copies it owns until told to close."""
    import cloudpickle  # type: ignore[import-untyped]

    conn = Connection(fd)
    copies = Copies(cloudpickle.loads(conn.recv_bytes()))
    while True:
        try:
            cmd, arg = conn.recv()
        except (EOFError, OSError):
            break
        try:
            if cmd == "close":
                copies.close()
                conn.send(("ok", None))
                break
            conn.send(("ok", getattr(copies, cmd)(*arg)))
        except Exception:  # the message crosses the process boundary; the main process raises
            conn.send(("error", traceback.format_exc(limit=8)))
    conn.close()


class _Worker:
    """A clean interpreter (not a fork of this one: no threads, no re-run main module) that
    owns some copies; talks over a socket pair."""

    def __init__(self, payload: bytes) -> None:
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        paths = [p for p in sys.path if p and os.path.isdir(p)]
        env["PYTHONPATH"] = os.pathsep.join([os.getcwd(), *paths])
        code = f"from envs.pool import serve; serve({theirs.fileno()})"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], pass_fds=[theirs.fileno()], env=env
        )
        theirs.close()
        self.conn = Connection(mine.detach())
        self.conn.send_bytes(payload)

    def send(self, cmd: str, *arg: Any) -> None:
        self.conn.send((cmd, arg))

    def recv(self) -> Any:
        try:
            status, out = self.conn.recv()
        except (EOFError, OSError) as exc:
            raise EnvError(f"an environment worker died (exit code {self.proc.poll()})") from exc
        if status != "ok":
            raise EnvError(f"an environment worker failed:\n{out}")
        return out


class EnvPool:
    """Copies of one environment lent out as slots; batch calls on any subset of slots."""

    def __init__(self, recipe: EnvRecipe, workers: int = 0) -> None:
        if int(workers) < 0:
            raise EnvError(f"workers must be >= 0, got {workers}")
        self.recipe = recipe
        self.n_workers = int(workers)
        self.local = Copies(recipe) if self.n_workers == 0 else None
        self._workers: list[_Worker] = []
        self.place: list[tuple[int, int]] = []  # slot -> (worker, local copy index)
        self.free: list[int] = []
        self.sizes = [0] * max(1, self.n_workers)

    # -- slots ----------------------------------------------------------------------------
    def _start_workers(self) -> None:
        if self._workers or self.n_workers == 0:
            return
        import cloudpickle

        payload = cloudpickle.dumps(self.recipe)
        self._workers = [_Worker(payload) for _ in range(self.n_workers)]

    def lease(self, n: int) -> list[int]:
        """``n`` slots (copies made as needed); give them back with :meth:`release`."""
        n = int(n)
        take = sorted(self.free)[:n]
        self.free = [s for s in self.free if s not in set(take)]
        need = n - len(take)
        if need > 0:
            self._start_workers()
            for _ in range(need):
                w = int(np.argmin(self.sizes))
                self.place.append((w, self.sizes[w]))
                self.sizes[w] += 1
                take.append(len(self.place) - 1)
            if self.local is not None:
                self.local.grow(self.sizes[0])
            else:
                for w, worker in enumerate(self._workers):
                    worker.send("grow", self.sizes[w])
                for worker in self._workers:
                    worker.recv()
        return take

    def release(self, slots: Sequence[int]) -> None:
        self.free.extend(s for s in slots if s not in self.free)

    @property
    def size(self) -> int:
        return len(self.place)

    # -- batch calls ------------------------------------------------------------------------
    def _scatter(self, cmd: str, slots: Sequence[int], items: list[Any]) -> list[Any]:
        """Send each worker its share of ``items`` (one per slot); the results per worker."""
        if self.local is not None:
            local = [(self.place[s][1], *it) for s, it in zip(slots, items, strict=True)]
            return [getattr(self.local, cmd)(local)]
        shares: list[list[Any]] = [[] for _ in self._workers]
        for s, it in zip(slots, items, strict=True):
            w, i = self.place[s]
            shares[w].append((i, *it))
        for w, share in enumerate(shares):
            if share:
                self._workers[w].send(cmd, share)
        return [self._workers[w].recv() if share else None for w, share in enumerate(shares)]

    def _gather(self, slots: Sequence[int], parts: list[Any], width: int) -> list[Any]:
        """Put per-worker results back in the order of ``slots``."""
        if self.local is not None:
            return list(parts[0])
        order: list[list[int]] = [[] for _ in self._workers]
        for k, s in enumerate(slots):
            order[self.place[s][0]].append(k)
        out: list[Any] = []
        for col in range(width):
            pieces = [(order[w], p[col]) for w, p in enumerate(parts) if p is not None]
            first = pieces[0][1]
            if isinstance(first, np.ndarray):
                arr = np.empty((len(slots), *first.shape[1:]), first.dtype)
                for where, vals in pieces:
                    arr[where] = vals
                out.append(arr)
            else:
                lst: list[Any] = [None] * len(slots)
                for where, vals in pieces:
                    for j, v in zip(where, vals, strict=True):
                        lst[j] = v
                out.append(lst)
        return out

    def reset(
        self,
        slots: Sequence[int],
        seeds: Sequence[int | None],
        states: Sequence[Restore | None] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Reset ``slots`` (with ``seeds``); where ``states[i]`` is given, restore it."""
        st = list(states) if states is not None else [None] * len(slots)
        items = list(zip(seeds, st, strict=True))
        f, s = self._gather(slots, self._scatter("reset", slots, items), 2)
        return f, s

    def step(self, slots: Sequence[int], actions: Sequence[Any]) -> Batch:
        items = [(a,) for a in actions]
        f, s, te, tr, infos = self._gather(slots, self._scatter("step", slots, items), 5)
        return f, s, te, tr, infos

    def call(self, slot: int, name: str, *args: Any, **kwargs: Any) -> Any:
        """``getattr(copy, name)(*args, **kwargs)`` (or the attribute) on one slot's copy."""
        w, i = self.place[slot]
        if self.local is not None:
            return self.local.call(i, name, args, kwargs)
        self._workers[w].send("call", i, name, args, kwargs)
        return self._workers[w].recv()

    def close(self) -> None:
        if self.local is not None:
            self.local.close()
        for worker in self._workers:
            try:
                worker.send("close")
                worker.recv()
            except (EOFError, OSError, EnvError):
                pass
            try:
                worker.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                worker.proc.kill()
                worker.proc.wait()
            worker.conn.close()
        self._workers = []
        self.place, self.free, self.sizes = [], [], [0] * max(1, self.n_workers)
