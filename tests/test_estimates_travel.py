"""A reused edge's estimate travels with its policy to a worker process: where the worker's
copy of the factory is the one the rollouts were made with (by content digest), the edge is not
rolled out again (the same rollouts would come back, seeded by what the estimate's key holds)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from test_warm_start import FIRST, HOP, nine, session, tiny

import envs
import refine.learn.session as session_module
from refine.learn.session import Session
from refine.parallel.base import Shared, digest, same_digest
from spectrl.graph import AbstractGraph

__all__ = ["nine"]


def test_an_estimate_travels_with_its_policy_and_is_known_beside_the_factorys_copy(
    nine: tuple[AbstractGraph, envs.RoomsEdgeEnvFactory],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    s = session(nine)  # FIRST trained and estimated here
    copy = pickle.loads(pickle.dumps(s.policies[FIRST]))
    ((_key, (held, ro)),) = copy.estimates.items()
    assert held == digest(s.factory) and np.array_equal(ro.success, s.rollouts[FIRST].success)
    worker_factory = pickle.loads(pickle.dumps(Shared(s.factory))).obj  # as a worker has it
    assert worker_factory is not s.factory and digest(worker_factory) == held
    other = Session("dirl", nine[0], worker_factory, tiny(), horizons={HOP: 40})
    other.set_starts("START", None)
    other.reuse(FIRST, copy)

    def no_rollouts(*args: object, **kw: object) -> None:
        raise AssertionError("a known estimate was rolled out again")

    monkeypatch.setattr(session_module, "evaluate", no_rollouts)
    got = other.final_eval(FIRST)
    assert FIRST in other.kept and np.array_equal(got.success, ro.success)
    assert not same_digest("0" * 64, worker_factory) and not same_digest(s.factory, s.factory)


def test_an_objects_first_digest_is_kept_and_a_send_gives_it() -> None:
    obj = {"rooms": [1, 2, 3]}
    sent = pickle.dumps(Shared(obj))
    first = digest(obj)
    copy = pickle.loads(sent).obj
    assert copy is not obj and digest(copy) == first  # the worker's copy: the digest it came with
    obj["rooms"].append(4)  # as documented: a later change is not noticed here...
    assert digest(obj) == first
    pickle.dumps(Shared(obj))  # ...and a send after it does not move the kept digest
    assert digest(obj) == first and pickle.loads(pickle.dumps(Shared(obj))).obj == obj
