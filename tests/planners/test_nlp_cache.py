"""The disk cache of built NLPs (`planners.to.nlp_cache`): a later plan of the same inputs loads
the NLP instead of building it, and solves it to the same numbers."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from planners.to import nlp_cache
from planners.to.formulation import NlpFormulation, TOConfig
from planners.to.solver import plan
from wl_envs.scenarios import make_scenario

SCENARIO = make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0))


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("nlp_cache")  # the compiled kernels are shared by the tests here


@pytest.fixture
def cache(root, monkeypatch):
    """An empty NLP cache (plan()'s default: compiled kernels)."""
    monkeypatch.setenv("WL_ENVS_CACHE", str(root))
    monkeypatch.setenv("WL_ENVS_TO_CODEGEN", "1")
    folder = root / "nlp"
    if folder.is_file():
        folder.unlink()
    shutil.rmtree(folder, ignore_errors=True)
    return folder


def test_a_cached_nlp_solves_to_the_same_plan(cache):
    """The second plan of one scenario loads the NLP from disk (one entry, a `CachedNlp`) and
    IPOPT takes the same iterations to the same decision vector (bit for bit: the same functions
    on the same numbers); what the cached form does not keep (the rows' times) comes from the full
    formulation, built on demand, and equals a fresh build's."""
    first = plan(SCENARIO)
    assert isinstance(first.nlp, NlpFormulation)
    assert len(list(cache.glob("*.pkl"))) == 1
    second = plan(SCENARIO)
    assert isinstance(second.nlp, nlp_cache.CachedNlp)
    assert second.stats["iterations"] == first.stats["iterations"]
    np.testing.assert_array_equal(second.w, first.w)
    np.testing.assert_array_equal(second.lam_g, first.lam_g)
    np.testing.assert_array_equal(second.trajectory.base_pos, first.trajectory.base_pos)
    assert second.trajectory.meta["feasibility"] == first.trajectory.meta["feasibility"]
    assert second.nlp.graph_hash == first.nlp.graph_hash
    np.testing.assert_array_equal(second.nlp.row_times(second.w), first.nlp.row_times(first.w))
    assert second.stats["nlp_build_s"] < first.stats["nlp_build_s"]


def test_one_entry_serves_every_goal_of_a_structure(cache, monkeypatch):
    """A trot to another goal (and yaw) loads the entry of the first (the goal and the guess enter
    the NLP only through its start point and bounds, `NlpFormulation.initial_point`) and solves
    to the plan a fresh build gives, bit for bit: same rows, bounds, start and graph."""
    plan(make_scenario("TrotForward", duration=1.2, goal_xy=(0.3, 0.0)), check=False)
    other = make_scenario("TrotForward", duration=1.2, goal_xy=(0.35, 0.05), goal_yaw=0.1)
    cached = plan(other, check=False)
    assert isinstance(cached.nlp, nlp_cache.CachedNlp) and len(list(cache.glob("*.pkl"))) == 1
    monkeypatch.setenv("WL_ENVS_NLP_CACHE", "0")
    fresh = plan(other, check=False)
    assert isinstance(fresh.nlp, NlpFormulation)
    assert fresh.nlp.graph_hash == cached.nlp.graph_hash
    for name in ("w0", "lbw", "ubw", "lbg", "ubg"):
        np.testing.assert_array_equal(getattr(cached.nlp, name), getattr(fresh.nlp, name))
    assert cached.stats["iterations"] == fresh.stats["iterations"]
    np.testing.assert_array_equal(cached.w, fresh.w)


def test_the_key_follows_the_structure_and_the_cache_can_be_off(cache, monkeypatch):
    """Another config is another entry; a damaged entry is rebuilt and replaced, not an error;
    with ``WL_ENVS_NLP_CACHE=0`` nothing is stored."""
    plan(SCENARIO, config=TOConfig(max_iter=200))
    plan(SCENARIO, config=TOConfig(max_iter=201))
    assert len(list(cache.glob("*.pkl"))) == 2
    for entry in cache.glob("*.pkl"):
        entry.write_bytes(b"not a pickle")
    rebuilt = plan(SCENARIO, config=TOConfig(max_iter=200))
    assert isinstance(rebuilt.nlp, NlpFormulation) and rebuilt.stats["success"]
    assert isinstance(plan(SCENARIO, config=TOConfig(max_iter=200)).nlp, nlp_cache.CachedNlp)
    monkeypatch.setenv("WL_ENVS_NLP_CACHE", "0")
    assert isinstance(plan(SCENARIO, config=TOConfig(max_iter=199)).nlp, NlpFormulation)
    assert len(list(cache.glob("*.pkl"))) == 2


def test_an_unwritable_cache_costs_the_entry_not_the_plan(cache):
    """Where the entry cannot be written (here the cache folder's name is taken by a file) the
    plan is made and returned, with a warning."""
    cache.write_text("not a folder")
    result = plan(SCENARIO)
    assert result.stats["success"] and isinstance(result.nlp, NlpFormulation) and cache.is_file()
