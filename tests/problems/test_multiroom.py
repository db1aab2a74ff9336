"""Rooms as sets and training on several rooms at once (``train_on``,
``room_fitness``): which entries a config's ``rooms`` make, the joint
fitness against single-room rollouts, the success level of a normalised
fitness, and a sweep whose room axis comes from the problem's entries."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from gepjax import evolve
from gepjax.errors import UserError
from gepjax.experiments import build
from gepjax.experiments import sweep as sweeps
from gepjax.experiments.config import ConfigError, load_config
from gepjax.problems.wallfollow import task as wt
from gepjax.task import SUCCESS_TOL, succeeded

BASE = {"seconds": 0.5, "population": 6}


def _cfg(**kw):
    return load_config({**BASE, **kw})


def _entries(**kw):
    return [(e.name, [r.name for r in e.rooms], e.joint) for e in wt.room_entries(_cfg(**kw))]


def test_entries_of_rooms_and_sets(tmp_path):
    assert _entries(rooms=["env1", "env2"]) == [("env1", ["env1"], False), ("env2", ["env2"], False)]
    assert _entries(rooms=["generated:0-2"]) == [(f"generated:{s}", [f"generated:{s}"], False) for s in range(3)]
    assert _entries(rooms=["generated:0-2"], train_on="all") == [
        ("generated:0-2", ["generated:0", "generated:1", "generated:2"], True)
    ]
    assert _entries(rooms=["env1", "env2"], train_on="all") == [("env1+env2", ["env1", "env2"], True)]
    assert _entries(rooms=["env2", "env1+generated:1"]) == [
        ("env2", ["env2"], False),
        ("env1+generated:1", ["env1", "generated:1"], True),
    ]
    from sims.wallfollow import generate_room

    for s in (5, 6):
        (tmp_path / f"r{s}.txt").write_text(generate_room(s))
    names = [n for n, _, _ in _entries(rooms=[str(tmp_path)])]
    assert names == [str(tmp_path / "r5.txt"), str(tmp_path / "r6.txt")]
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "r7.txt").write_text(generate_room(7))
    assert [n for n, _, _ in _entries(rooms=[str(tmp_path / "one")])] == [str(tmp_path / "one" / "r7.txt")]
    # every single-room entry's name loads that room again
    from sims.wallfollow import load_room

    assert load_room(names[0]).max_fitness == wt.room_entries(_cfg(rooms=[str(tmp_path)]))[0].rooms[0].max_fitness


@pytest.mark.parametrize(
    "rooms, words",
    [
        (["env1", "env1"], ["repeat"]),
        (["env1", "generated:0-1", "generated:1"], ["generated:1", "more than once"]),
        (["env1+env1"], ["more than once"]),
        (["env1+"], ["empty"]),
        (["no-such-room"], ["no-such-room"]),
    ],
)
def test_bad_room_lists_name_the_field(rooms, words):
    with pytest.raises((ConfigError, UserError)) as e:
        build.instances(_cfg(rooms=rooms))
    msg = str(e.value)
    assert msg.startswith("rooms:") and "\n" not in msg
    for w in words:
        assert w in msg, msg


def _fitness(cfg, pop):
    task = build.build_task(cfg)
    fn = jax.jit(lambda p, ep: evolve.evaluate_fitness(cfg.spec(), task, p, ep, jax.random.key(0)))
    return np.array([np.asarray(fn(pop, build.evolve_params(cfg, inst.params))) for inst in build.instances(cfg)])


@pytest.mark.parametrize("room_fitness", ["mean", "min"])
def test_joint_fitness_is_the_statistic_of_normalised_single_rooms(room_fitness):
    single = _cfg(rooms=["env1", "env2"], seconds=2.0)
    pop = evolve._init(jax.random.key(1), single.spec(), 32).population
    each = _fitness(single, pop) / np.array([[72.0], [76.0]])  # Table I
    joint = _cfg(rooms=["env1", "env2"], seconds=2.0, train_on="all", room_fitness=room_fitness)
    got = _fitness(joint, pop)
    assert got.shape == (1, 32)
    want = each.mean(axis=0) if room_fitness == "mean" else each.min(axis=0)
    np.testing.assert_allclose(got[0], want, rtol=2e-6, atol=1e-6)
    # a padded entry (env1 beside a joint set of two) ignores its padding
    mixed = _fitness(_cfg(rooms=["env1", "env1+env2"], seconds=2.0, room_fitness=room_fitness), pop)
    np.testing.assert_allclose(mixed[0], each[0], rtol=2e-6, atol=1e-6)
    np.testing.assert_allclose(mixed[1], want, rtol=2e-6, atol=1e-6)


def test_success_of_a_normalised_fitness_means_every_room_covered():
    cfg = _cfg(rooms=["generated:0-7"], train_on="all")
    entries = wt.room_entries(cfg)
    task = build.build_task(cfg)
    m = max(r.max_fitness for r in entries[0].rooms)
    assert task.success_level == pytest.approx(1.0 - SUCCESS_TOL / (8 * m))
    inst = build.instances(cfg)[0]
    assert inst.max_fitness == 1.0
    assert bool(succeeded(task, np.float32(1.0), inst.max_fitness))
    # one missed cell in the largest room: below the level (the plain rule
    # 1.0 - SUCCESS_TOL would accept it once 8 m > 1000)
    one_missed = np.float32(1.0 - 1.0 / (8 * m))
    assert not bool(succeeded(task, one_missed, inst.max_fitness))
    assert wt.joint_success_level(entries, "min") == pytest.approx(1.0 - SUCCESS_TOL / m)
    assert cfg.problem.work(cfg) == 8 * wt.n_steps(cfg)
    # a single room keeps the plain rule: its maximum less the tolerance
    plain = _cfg(rooms=["env1"])
    assert build.build_task(plain).success_level is None and build.instances(plain)[0].max_fitness == 72.0


def test_sweep_takes_its_room_axis_from_the_entries(tmp_path):
    cfg = sweeps.resolve(_cfg(rooms=["generated:0-1", "env1+env2"]), ["runs=2", "generations=2", "chunk=2"])
    res = sweeps.sweep(cfg, progress=False, out=tmp_path)
    names = ["generated:0", "generated:1", "env1+env2"]
    assert res.rooms == names and res.max_fitness.tolist() == [1.0] * 3
    assert res.best_fitness.shape == (1, 3, 2, 2) and np.all(res.best_fitness <= 1.0)
    import json

    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["rooms"] == names and summary["max_fitness"] == dict.fromkeys(names, 1.0)
    assert res.meta["robot_steps"] == 3 * 2 * 2 * 6 * 2 * wt.n_steps(cfg)  # every entry padded to 2 rooms
    from sims.wallfollow import load_rooms

    each = build.instances(_cfg(rooms=["generated:0-1"]))
    assert [i.max_fitness for i in each] == [float(r.max_fitness) for r in load_rooms("generated:0-1")]


def test_simulator_errors_become_one_line_user_errors(tmp_path):
    """The problem turns the simulator's errors into UserErrors with the same
    message, so the runner only catches UserError."""
    from sims.wallfollow import MapError, load_room

    with pytest.raises(MapError) as sim_err:
        load_room("env9")
    with pytest.raises(UserError) as err:
        wt.named_rooms("env9")
    assert (err.value.field, err.value.message) == ("rooms", f"'env9': {sim_err.value}")
    (tmp_path / "open.txt").write_text("#####\n#>...\n#####\n")
    with pytest.raises(UserError, match="not closed") as err:
        wt.named_rooms([str(tmp_path / "open.txt")], field="room")
    assert err.value.field == "room" and "\n" not in str(err.value)
    import types

    cfg = _cfg()
    keys = (
        "dt",
        "wheel_distance",
        "collision_penalty",
        "wander_penalty",
        "stationary_penalty",
        "max_wheel_speed",
        "sensor_noise",
        "motor_noise",
    )
    bad = types.SimpleNamespace(**{**{k: getattr(cfg, k) for k in keys}, "wheel_distance": -1.0})
    with pytest.raises(UserError) as err:
        wt.sim_params_of(bad)
    assert (err.value.field, err.value.message) == ("wheel_distance", "wheel_distance must be > 0.0, got -1.0")
