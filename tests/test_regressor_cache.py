"""The regressor's disk cache (drake_rbfn.mechanisms.regressor_cache): built once, never stale.

Each test uses a cache folder of its own (DRAKE_RBFN_CACHE). The routes read back from an
entry are compared with freshly built ones at random states (1e-12 of Y's scale: the same
arithmetic but for the lumping's storage as float64, exact) and every damaged entry must be
said in one line and rebuilt, the run's regressor then the fresh one.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_rbfn import load_mechanism
from drake_rbfn.mechanisms import regressor_cache
from drake_rbfn.mechanisms.regressor import ActiveJointRegressor
from test_foreign_robots import three_loop


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("DRAKE_RBFN_CACHE", str(folder))
    return folder


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    """The five-bar (symbolic route) and the three-loop linkage with CAD frames (per body)."""
    return {"fivebar": load_mechanism("fivebar", 0.9),
            "three_loop": load_mechanism(three_loop(tmp_path_factory.mktemp("robots")), 0.9)}


def _build(mech, lines=None):
    return ActiveJointRegressor(mech.dynamics, name=mech.name,
                                log=(lines.append if lines is not None else None))


def _same_regressor(a, b, mech):
    rng = np.random.default_rng(0)
    q_a0 = mech.numeric_kinematics.reference_positions[mech.active_q_index]
    for _ in range(3):
        q_a = q_a0 + 0.02 * rng.normal(size=q_a0.size)
        v, w, vdot = rng.normal(size=(3, q_a0.size))
        Y = b(q_a, v, w, vdot)
        np.testing.assert_allclose(a(q_a, v, w, vdot), Y, rtol=0,
                                   atol=1e-12 * np.abs(Y).max())
    np.testing.assert_allclose(a.theta_of(mech), b.theta_of(mech), rtol=1e-12, atol=0)
    assert a.parameter_names == b.parameter_names


@pytest.mark.parametrize(("name", "method"), [("fivebar", "symbolic"),
                                              ("three_loop", "per_body")])
def test_a_route_is_built_once_and_read_back(name, method, robots, cache):
    mech = robots[name]
    first = _build(mech)
    assert first.method == method and not first.from_cache
    assert len(list(cache.glob("regressor-*.npz"))) == 1
    second = _build(mech)
    assert second.from_cache and second.method == method
    _same_regressor(second, first, mech)


def test_another_robot_is_another_entry(robots, cache):
    _build(robots["fivebar"])
    other = _build(load_mechanism("fivebar", 1.0))  # the true model: other inertias
    assert not other.from_cache
    assert len(list(cache.glob("regressor-*.npz"))) == 2


def test_an_unreadable_entry_is_rebuilt_in_one_line(robots, cache):
    mech = robots["fivebar"]
    fresh = _build(mech)
    (entry,) = cache.glob("regressor-*.npz")
    entry.write_bytes(b"not a cache entry")
    lines = []
    again = _build(mech, lines)
    assert not again.from_cache
    assert lines == [f"regressor cache entry {entry.name} is unreadable (ValueError); rebuilt"]
    _same_regressor(again, fresh, mech)
    assert _build(mech).from_cache  # overwritten with a good one


@pytest.mark.parametrize("name", ["fivebar", "three_loop"])
def test_a_stale_entry_is_never_used(name, robots, cache):
    """An entry whose key matches but whose content does not describe the robot (here its
    lumping altered, as a stale or tampered file would be) fails the check against the
    plant's own dynamics and is rebuilt."""
    mech = robots[name]
    fresh = _build(mech)
    (entry,) = cache.glob("regressor-*.npz")
    with np.load(entry) as npz:
        data = {k: npz[k] for k in npz.files}
    if "lumping" in data:  # per body: the base parameters' lumping
        data["lumping"] = data["lumping"] * 1.01
    else:  # symbolic: the compiled lumped parameters, the first one 1 % off
        meta = json.loads(str(data["meta"]))
        meta["theta_source"] = meta["theta_source"].replace("out[(0,)] = ", "out[(0,)] = 1.01 * ")
        assert "1.01 *" in meta["theta_source"]
        data["meta"] = np.array(json.dumps(meta))
    np.savez(entry, **data)
    lines = []
    again = _build(mech, lines)
    assert not again.from_cache
    assert len(lines) == 1 and lines[0].startswith(
        f"regressor cache entry for {mech.name} ({fresh.method}) does not reproduce its "
        "dynamics (error ")
    _same_regressor(again, fresh, mech)


def test_the_key_follows_the_format_the_code_and_the_route(robots, monkeypatch):
    plant = robots["fivebar"].plant
    key = regressor_cache.entry_key(plant, "symbolic", "code")
    assert regressor_cache.entry_key(plant, "per_body", "code") != key
    assert regressor_cache.entry_key(plant, "symbolic", "other code") != key
    monkeypatch.setattr(regressor_cache, "FORMAT", regressor_cache.FORMAT + 1)
    assert regressor_cache.entry_key(plant, "symbolic", "code") != key
