"""The disk cache of built NLPs (`planners.to.nlp_cache`): a later plan of the same inputs loads
the NLP instead of building it, and solves it to the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from planners.to import nlp_cache
from planners.to.formulation import NlpFormulation, TOConfig
from planners.to.solver import plan
from wl_envs.scenarios import make_scenario

SCENARIO = make_scenario("Drive", duration=1.0, goal_xy=(0.8, 0.0))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WL_ENVS_CACHE", str(tmp_path))
    return tmp_path / "nlp"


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


def test_the_key_follows_the_inputs_and_the_cache_can_be_off(cache, monkeypatch):
    """Another goal or config is another entry; a damaged entry is rebuilt and replaced, not an
    error; with ``WL_ENVS_NLP_CACHE=0`` nothing is stored."""
    config = TOConfig(max_iter=200)
    plan(SCENARIO, config=config)
    plan(make_scenario("Drive", duration=1.0, goal_xy=(0.7, 0.0)), config=config)
    assert len(list(cache.glob("*.pkl"))) == 2
    for entry in cache.glob("*.pkl"):
        entry.write_bytes(b"not a pickle")
    rebuilt = plan(SCENARIO, config=config)
    assert isinstance(rebuilt.nlp, NlpFormulation) and rebuilt.stats["success"]
    assert isinstance(plan(SCENARIO, config=config).nlp, nlp_cache.CachedNlp)
    monkeypatch.setenv("WL_ENVS_NLP_CACHE", "0")
    assert isinstance(plan(SCENARIO, config=TOConfig(max_iter=199)).nlp, NlpFormulation)
    assert len(list(cache.glob("*.pkl"))) == 2
