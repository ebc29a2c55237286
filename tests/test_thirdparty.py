"""Third-party Gymnasium environments named by a spec's [env] table: every error with its
message, the reset-state check, outward float32 bounds, the restore fast path, worker processes,
and a run through the CLI that is certified."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tests.tiny_env  # registers tinyenvs/Point-v0
from envs.gym_replay import GymReplayFactory
from envs.thirdparty import factory_for, outward
from refine.app import resolve
from refine.cli import main
from refine.learn.path import run_path
from refine.learn.rollouts import run_edge
from spectrl.errors import SpecError
from spectrl.graph import AbstractGraph
from spectrl.regions import Region
from spectrl.specfile import load_spec, loads_spec

SPEC = """name = "tiny"
dim = 2
initial = "START"
formula = "achieve MID; achieve GOAL"

[env]
id = "tinyenvs/Point-v0"
modules = ["tests.tiny_env"]
horizon = 20

[regions.START]
box = { lo = [0, 0], hi = [1, 1] }

[regions.MID]
box = { lo = [2, 0], hi = [3, 1] }

[regions.GOAL]
box = { lo = [2, 2], hi = [3, 3] }
"""
HORIZON = "horizon = 20"


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


ERRORS = [
    # (change, where (line:col and field), what the message says)
    (
        ('id = "tinyenvs/Point-v0"', 'id = "tinyenvs/Pont-v0"'),
        ":7:1: [env].id:",
        "Did you mean: `Point`?",
    ),
    (
        ('id = "tinyenvs/Point-v0"\nmodules = ["tests.tiny_env"]', 'id = "CartPol-v1"'),
        ":7:1: [env].id:",
        "Did you mean: `CartPole`?; if a package registers it, name that package in [env].modules",
    ),
    (
        (
            '[env]\nid = "tinyenvs/Point-v0"\nmodules = ["tests.tiny_env"]\nhorizon = 20',
            'env = "CartPol-v1"',
        ),
        ":6:1: env:",
        "Did you mean: `CartPole`?; if a package registers it, write an [env] table instead: "
        'id = "CartPol-v1"',
    ),
    (('"tests.tiny_env"', '"tests.no_such_module"'), ":8:1: [env].modules:", "cannot import"),
    (
        (HORIZON, f"{HORIZON}\nmap = [0]"),
        ":10:1: [env].map:",
        "selects 1 coordinates [0], but dim = 2",
    ),
    ((HORIZON, f"{HORIZON}\nmap = [0, 7]"), ":10:1: [env].map:", "index 7 is out of range"),
    (
        ("lo = [2, 2], hi = [3, 3]", "lo = [12, 2], hi = [13, 3]"),
        ":17:10: regions.GOAL:",
        "region 'GOAL' lies outside the observation bounds [-4.1..4.1, -4.1..4.1]",
    ),
    (
        (HORIZON, f"{HORIZON}\nkwargs = {{ dict_obs = true }}"),
        ":6:1: [env].map:",
        "the observation is a Dict with keys ['noise', 'pos']; name one",
    ),
    (
        (HORIZON, f'{HORIZON}\nkwargs = {{ dict_obs = true }}\nmap = {{ key = "p" }}'),
        ":11:1: [env].map:",
        "the observation has no key 'p'",
    ),
    ((HORIZON, f"{HORIZON}\nkwargs = {{ wat = 1 }}"), ":10:1: [env].kwargs:", "unexpected keyword"),
    (
        (HORIZON, f'{HORIZON}\nset_state = "tests.tiny_env:bad_set_state"'),
        ":10:1: [env].set_state:",
        "must put env in that state and return its observation",
    ),
    (
        (HORIZON, f'{HORIZON}\nset_state = "tests.tiny_env:nope"'),
        ":10:1: [env].set_state:",
        "cannot load tests.tiny_env:nope",
    ),
    ((HORIZON, f"{HORIZON}\nwat = 3"), ":10:1: [env].wat:", "unknown field 'wat'"),
    ((HORIZON, "horizon = 0"), ":9:1: [env].horizon:", "expected an integer from 1"),
    ((HORIZON, "horizon = 40.5"), ":9:1: [env].horizon:", "to 10000000, got 40.5"),
    ((HORIZON, f"{HORIZON}\nmap = 'nomodule'"), ":10:1: [env].map:", "'package.module:function'"),
    ((HORIZON, f"{HORIZON}\nworkers = true"), ":10:1: [env].workers:", "expected an integer"),
    ((HORIZON, f"{HORIZON}\nkwargs = {{ a = nan }}"), ":10:1: [env].kwargs:", "kwargs.a is nan"),
    (
        (HORIZON, f"{HORIZON}\nbounds = {{ lo = [0, 0], hi = [1] }}"),
        ":10:1: [env].bounds:",
        "hi: expected 2 numbers (dim = 2)",
    ),
    (('modules = ["tests.tiny_env"]', "modules = ['a b']"), ":8:1: [env].modules:", "not a module"),
    (
        (HORIZON, f"{HORIZON}\nkwargs = {{ tuple_actions = true }}"),
        ":7:1: [env].id:",
        "which PPO cannot: its action space must be a Box, Discrete, MultiDiscrete or MultiBinary",
    ),
    (
        ('id = "tinyenvs/Point-v0"', 'id = "tinyenvs/Script-v0"\nworkers = 1'),
        ":8:1: [env].workers:",
        "is registered by the script that runs (its entry point is in __main__)",
    ),
]


def _scripted() -> tests.tiny_env.TinyPoint:
    return tests.tiny_env.TinyPoint()


_scripted.__module__ = "__main__"  # as if the user's script had registered the id
if "tinyenvs/Script-v0" not in gym.registry:
    gym.register("tinyenvs/Script-v0", entry_point=_scripted, max_episode_steps=40)


@pytest.mark.parametrize(("change", "where", "what"), ERRORS)
def test_every_env_error_names_file_line_and_field(
    tmp_path: Path, change: tuple[str, str], where: str, what: str
) -> None:
    assert change[0] in SPEC
    p = _write(tmp_path, SPEC.replace(*change))
    with pytest.raises(SpecError) as err:
        resolve(str(p))
    msg = str(err.value)
    assert msg.startswith(f"{p}{where}"), msg
    assert what in msg, msg


def test_a_spec_whose_initial_region_misses_the_resets_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = _write(tmp_path, SPEC.replace(HORIZON, f"{HORIZON}\nkwargs = {{ start_hi = 1.5 }}"))
    with pytest.raises(SpecError, match=r"refusing to run: only \d+ of 100 reset states"):
        resolve(str(p))
    assert main(["run", str(p), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{p}:12:10: regions.START: refusing to run" in err and "lie in β(START)" in err
    assert not (tmp_path / "run" / "certified.json").exists()


def test_resolving_reports_the_share_and_binds_the_map(tmp_path: Path) -> None:
    tgt = resolve(str(_write(tmp_path, SPEC)))
    assert "100 of 100 reset states of tinyenvs/Point-v0 (100%) lie in β(START)" in tgt.notes
    assert tgt.spec.env_table is not None and tgt.spec.env_table.map is not None
    assert tgt.spec.env_table.map.indices == (0, 1)  # the default map, made explicit
    again = loads_spec(tgt.spec.to_toml())
    assert again.env_table == tgt.spec.env_table and again.compile() == tgt.graph


def test_float32_bounds_are_rounded_outward_to_short_rationals(tmp_path: Path) -> None:
    f32 = np.float32
    lo, hi = outward(
        np.array([f32(-1.2), -np.inf, f32(3.4e38)]), np.array([f32(0.6), f32(4.1), f32(1)])
    )
    assert [str(x) for x in lo[:1]] == ["-1200001/1000000"] and lo[1] is None and lo[2] is None
    assert [str(x) for x in hi] == ["600001/1000000", "41/10", "1"]
    mc = (
        'name = "mc"\nenv = "MountainCarContinuous-v0"\ndim = 2\ninitial = "S"\n'
        'formula = "achieve G"\n[regions.S]\nbox = { lo = [-0.6, -0.01], hi = [-0.4, 0.01] }\n'
        "[regions.G]\nbox = { lo = [0.45, -1], hi = [0.7, 1] }\n"
    )
    tgt = resolve(str(_write(tmp_path, mc, "mc.toml")))
    assert tgt.factory.bounds is not None
    assert np.allclose(tgt.factory.bounds[0], [-1.200001, -0.070001])
    from refine.learn import target_point

    centre = target_point(tgt.graph.vertices["G"], tgt.factory.bounds)  # no InvalidCoefficient
    assert tgt.graph.vertices["G"].contains(centre[None])[0] and abs(centre[1]) < 0.071
    assert tgt.spec.env == "MountainCarContinuous-v0" and 'id = "MountainCarContinuous-v0"' in (
        tgt.spec.to_toml()
    )


def test_restore_fast_path_and_function_maps(tmp_path: Path) -> None:
    spec = loads_spec(
        SPEC.replace(
            HORIZON,
            f'{HORIZON}\nkwargs = {{ dict_obs = true }}\nmap = {{ key = "pos" }}\n'
            'set_state = "tests.tiny_env:set_state"',
        )
    )
    assert spec.env_table is not None
    f, _ = factory_for(spec, spec.env_table)
    assert not f.replays
    init = f.initial_states(np.random.default_rng(0), 4)
    starts = np.array([[2.5, 0.5], [0.1, 0.2], *init[:2]])
    venv = f.make(4, task=None, starts=starts, target=np.zeros(2), seed=0, max_episode_steps=5)
    venv.reset()
    got = f.states(venv)
    assert np.allclose(got, starts, atol=1e-6)  # restored, and the env's own resets reproduced
    venv.close()
    fn = loads_spec(
        SPEC.replace(
            HORIZON, f'{HORIZON}\nkwargs = {{ dict_obs = true }}\nmap = "tests.tiny_env:xy"'
        )
    )
    assert fn.env_table is not None
    g, _ = factory_for(fn, fn.env_table)
    assert g.replays and g.features().shape == (3,)  # the whole (flattened) Dict observation
    f.close()
    g.close()


def test_a_setter_that_observes_gets_the_features_recorded_at_the_state() -> None:
    spec = loads_spec(
        SPEC.replace(HORIZON, f'{HORIZON}\nset_state = "tests.tiny_env:set_state_observed"')
    )
    assert spec.env_table is not None
    f, _ = factory_for(spec, spec.env_table)
    assert f.recipe.setter_observes
    v = f.make(
        2, task=None, starts=f.initial_states, target=np.zeros(2), seed=0, max_episode_steps=9
    )
    v.reset()
    v.step(np.array([[1.0, 0.5], [-0.5, 1.0]]))
    seen, feats = f.states(v).copy(), v.raw.copy()  # type: ignore[attr-defined]
    v.close()
    w = f.make(
        3,
        task=None,
        starts=np.vstack([seen, [[0.3, 0.3]]]),
        target=np.zeros(2),
        seed=1,
        max_episode_steps=9,
    )
    w.reset()
    given = w.get_attr("given")
    assert np.array_equal(given[0], feats[0]) and np.array_equal(given[1], feats[1])
    assert given[2] is None  # never visited: the setter gets the coordinates only
    w.close()
    f.close()


def test_worker_processes_step_like_this_process() -> None:
    def make(workers: int) -> GymReplayFactory:
        return GymReplayFactory(
            tests.tiny_env.TinyPoint, lambda o: np.asarray(o, np.float64), 2, 10, workers=workers
        )

    out = []
    for workers in (0, 1):
        f = make(workers)
        venv = f.make(
            3, task=None, starts=np.zeros((3, 2)), target=np.ones(2), seed=4, max_episode_steps=50
        )
        obs = [venv.reset()]
        for _ in range(3):
            obs.append(venv.step(np.tile([[1.0, -0.5]], (3, 1)))[0])
        venv.close()
        again = f.make(
            2, task=None, starts=np.zeros((2, 2)), target=np.ones(2), seed=4, max_episode_steps=5
        )
        assert f.pool.size == 3  # copies are reused, not made again
        again.close()
        f.close()
        out.append(np.array(obs))
    assert np.array_equal(out[0], out[1])


class _Push:
    """A policy that always moves by ``(dx, 0)``."""

    def __init__(self, dx: float) -> None:
        self.dx = dx

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.tile(np.array([[self.dx, 0.0]], np.float32), (len(obs), 1))


def _tiny(limit: int, **kwargs: object) -> GymReplayFactory:
    def make() -> object:
        return gym.make("tinyenvs/Point-v0", max_episode_steps=limit, **kwargs)

    return GymReplayFactory(make, lambda o: np.asarray(o, np.float64), 2, 20)


def test_a_run_is_judged_on_the_state_its_environment_ended_it_in() -> None:
    """An env that terminates on reaching its goal resets at once: the state it ended in is
    what the run is judged on (it was judged on the reset state, and never succeeded)."""
    f = _tiny(40, end_x=2.0)
    U, far = Region.universe(2), Region.box([2, -4], [3, 4])
    starts = f.initial_states(np.random.default_rng(0), 16)
    ro = run_edge(f, _Push(1.0), ("S", "F"), far, U, np.array([2.5, 0.5]), starts, 20, 0)
    assert ro.successes == 16 and all(far.contains(t[-1:])[0] for t in ro.trajectories)
    f.close()


def test_a_path_ends_where_its_environment_ends_the_episode() -> None:
    """Out to FAR and back home takes 4 or more steps of 0.5; an env cut at 3 resets into
    START, which is HOME, and must not count as home (it did: the run went on from the
    reset)."""
    home, far = Region.box([0, 0], [1, 1]), Region.box([2, 0], [3, 1])
    U = Region.universe(2)
    g = AbstractGraph(
        2, {"S": home, "F": far, "H": home}, {("S", "F"): U, ("F", "H"): U}, "S", frozenset({"H"})
    )
    pols = {("S", "F"): _Push(1.0), ("F", "H"): _Push(-1.0)}
    tps = {("S", "F"): np.array([2.5, 0.5]), ("F", "H"): np.array([0.5, 0.5])}
    for limit, want in ((3, 0.0), (40, 1.0)):
        f = _tiny(limit)
        runs = run_path(f, g, ["S", "F", "H"], pols, tps, 32, 0, 20)
        assert runs.p_hat == want, limit
        assert all(len(t) <= limit + 1 for t in runs.trajectories)
        f.close()


def test_a_horizon_past_the_environments_limit_is_refused(tmp_path: Path) -> None:
    p = _write(tmp_path, SPEC.replace(HORIZON, "horizon = 50"))  # the id's limit is 40
    with pytest.raises(SpecError) as err:
        resolve(str(p))
    msg = str(err.value)
    assert f"{p}:9:1: [env].horizon: 50 steps per edge, but tinyenvs/Point-v0 ends" in msg
    assert "kwargs = { max_episode_steps = 50 }" in msg
    ok = SPEC.replace(HORIZON, "horizon = 50\nkwargs = { max_episode_steps = 50 }")
    assert resolve(str(_write(tmp_path, ok, "ok.toml"))).factory.horizon == 50


def test_a_third_party_env_through_the_cli_is_certified(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _write(tmp_path, SPEC)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    args = ["run", "spec.toml", "--timesteps", "1024", "--n-eval", "16", "--max-refinements", "1"]
    assert main([*args, "--out", str(out), "--no-progress", "--quiet", "--seed", "1"]) == 0
    assert main(["--verify", str(out / "certified.json")]) == 0
    log = (out / "refinement.log").read_text()
    assert "100 of 100 reset states of tinyenvs/Point-v0 (100%) lie in β(START)" in log
    assert " AutoSpec on spec.toml: " in log.splitlines()[0]  # as named, not the absolute record
    monkeypatch.chdir(tmp_path / "run")  # the spec file was named relative to tmp_path
    assert main(["run", "--out", str(out), "--resume", "--quiet", "--no-progress"]) == 0
    monkeypatch.chdir(tmp_path)  # naming it as it was named is the same target
    assert main(["run", "spec.toml", "--out", str(out), "--resume", "--quiet"]) == 0
    meta = json.loads((out / "certified.json").read_text())["meta"]
    recorded = loads_spec(meta["spec_toml"])
    assert recorded.env_table is not None and recorded.env_table.id == "tinyenvs/Point-v0"
    assert recorded.env_table.map is not None and recorded.env_table.map.indices == (0, 1)
    assert load_spec(out / "spec.toml").env_table == recorded.env_table


@pytest.mark.parametrize("name", ["pointmaze/pointmaze.toml", "antmaze/antmaze.toml"])
def test_the_shipped_maze_specs_resolve_with_the_fast_path(name: str) -> None:
    pytest.importorskip("gymnasium_robotics")
    tgt = resolve(str(Path(__file__).resolve().parents[1] / "examples" / name))
    assert not tgt.factory.replays  # envs.maze:set_xy restores (x, y)
    assert any("100 of 100 reset states" in n for n in tgt.notes)
    starts = np.array([[4.0, 0.0] if "ant" in name else [2.0, 1.0]])  # free cells
    venv = tgt.factory.make(
        1, task=None, starts=starts, target=np.zeros(2), seed=0, max_episode_steps=3
    )
    venv.reset()
    assert np.allclose(tgt.factory.states(venv), starts, atol=1e-6)
    venv.close()
    tgt.factory.close()  # type: ignore[attr-defined]
