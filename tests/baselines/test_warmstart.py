"""The learned warm-start: a tiny dataset of flat-drive TO solves trains, its initialization
saves IPOPT iterations on a training sample, and bad output falls back to the heuristic."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from baselines.warmstart.dataset import Dataset, generate, load  # noqa: E402
from baselines.warmstart.evaluate import initializations, nearest  # noqa: E402
from baselines.warmstart.families import FAMILIES, Family, family_of, split_of  # noqa: E402
from baselines.warmstart.inference import LearnedStart  # noqa: E402
from baselines.warmstart.model import WarmStartModel  # noqa: E402
from planners.to.solver import plan, plan_with_fallback  # noqa: E402
from wl_envs.errors import UnknownNameError  # noqa: E402
from wl_envs.scenarios import SCENARIOS, make_scenario  # noqa: E402

# a narrow flat-drive family around the registered Drive (goal (2, 0, 0)): a handful of solves
TINY = Family("drive_tiny", "Drive", ((1.8, 2.2), (-0.1, 0.1), (-0.1, 0.1)))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    FAMILIES[TINY.name] = TINY
    try:
        root = tmp_path_factory.mktemp("warmstart")
        assert generate(TINY.name, 8, root, workers=1) == 8  # samples 0..7: test, val, 6 train
        assert generate(TINY.name, 8, root, workers=1) == 0  # resumable: nothing left to solve
        data = load(TINY.name, root)
        val = Dataset.concat(data.part("val"), data.part("test"))
        model, history = WarmStartModel.fit(data.part("train"), val, n_components=3, epochs=1500)
        yield root, data, model, history
    finally:
        FAMILIES.pop(TINY.name, None)


def test_splits_and_families():
    assert [split_of(i) for i in range(12)].count("test") == 2
    assert family_of(SCENARIOS["TrotForward"]) is FAMILIES["trot"]
    assert family_of(SCENARIOS["TrotCurve"]) is FAMILIES["trot"]
    assert family_of(SCENARIOS["Drive"]) is FAMILIES["drive"]
    assert family_of(SCENARIOS["PaceForward"]) is FAMILIES["pace"]
    assert family_of(SCENARIOS["OverlapWalkCurve"]) is FAMILIES["walk"]
    assert family_of(SCENARIOS["Slope"]) is FAMILIES["slope"]
    assert family_of(SCENARIOS["SlopeTrot"]) is FAMILIES["slope_trot"]
    assert family_of(SCENARIOS["Rough"]) is FAMILIES["rough"]
    # another terrain is not a member: a steeper ramp, rough ground of another seed
    assert family_of(make_scenario("Slope", angle=0.3)) is None
    assert family_of(make_scenario("Rough", seed=1)) is None
    assert family_of(SCENARIOS["Gap"]) is FAMILIES["gap"] and family_of(SCENARIOS["Stairs"]) is FAMILIES["stairs"]
    assert family_of(make_scenario("Gap", gap_width=0.2)) is None


def test_a_pinned_family_lays_its_members_out_on_the_base_schedule():
    """The gap's and the stair's own schedules move with the goal (a wheel swings where its path
    crosses the feature); their families' members all take the base scenario's."""
    from wl_envs.reference import contact_schedule
    from wl_envs.robot.params import default_robot_params

    robot = default_robot_params()
    for name in ("gap", "stairs"):
        fam = FAMILIES[name]
        member = fam.scenario(np.array([fam.ranges[0][1], 0.05, 0.06]))
        assert fam.contains(member)
        assert fam.schedule(robot) == contact_schedule(SCENARIOS[fam.base], robot) != contact_schedule(member, robot)
    assert FAMILIES["trot"].schedule(robot) is None  # a periodic gait's schedule does not move


def test_a_gap_member_is_planned_on_demand_from_the_learned_start():
    """`plan_with_fallback` (what `wl-plan` and `gym.make` with overrides use) starts a Gap member
    from the gap checkpoint on the registered Gap's schedule, hence its layout, and converges in a
    few iterations on a plan that passes the check (the heuristic takes ~90 on the registered Gap)."""
    from baselines.warmstart.inference import shipped_checkpoint

    model = WarmStartModel.load(shipped_checkpoint("gap"))
    scenario = FAMILIES["gap"].scenario(np.array([2.07, 0.05, 0.06]))
    result = plan_with_fallback(scenario)
    assert result.stats["initial_guess"] == "learned:gap" and result.stats["success"]
    assert len(result.w) == model.meta["layout_size"] == result.nlp.lbw.size
    assert result.stats["iterations"] <= 30


def test_trains_below_its_initial_validation_loss(tiny):
    _, data, _, history = tiny
    assert len(data.part("train")) == 6
    assert data.lam_g.shape == (len(data), data.lam_g.shape[1]) and data.lam_x.shape == data.w.shape
    # the stored derivatives with respect to (goal x, y, yaw): each column holds the goal entry's own, 1
    assert data.sensitivity_ok.all() and data.dw_dp.shape == (*data.w.shape, 3)
    assert data.dlam_g_dp.shape == (*data.lam_g.shape, 3)
    assert all(np.isclose(data.dw_dp[:, :, k], 1.0, atol=1e-4).any(axis=1).all() for k in range(3))
    assert history["val_loss"] < history["val_loss_init"]
    assert history["train_loss"][-1][1] < 0.1 * history["train_loss"][0][1]


def test_learned_initialization_saves_iterations_on_a_training_sample(tiny):
    _, data, model, _ = tiny
    train = data.part("train")
    i = int(np.argmax(train.iterations))  # the hardest training sample for the heuristic
    scenario = TINY.scenario(train.params[i])
    heuristic = plan(scenario)
    w, lam_g, lam_x = model.predict_warm_start(train.params[i])
    learned = plan(scenario, initial_guess=w, multipliers=(lam_g, lam_x))
    assert learned.stats["iterations"] < heuristic.stats["iterations"]


def test_checkpoint_round_trip_and_fallbacks(tiny, tmp_path):
    _, data, model, _ = tiny
    path = model.save(tmp_path / "drive.npz")
    again = WarmStartModel.load(path)
    p = data.part("train").params[0]
    assert np.allclose(again.predict(p), model.predict(p))
    assert again.meta["family"] == TINY.name and again.meta["layout_size"] == data.w.shape[1]
    for a, b in zip(again.predict_warm_start(p), model.predict_warm_start(p), strict=True):
        assert np.allclose(a, b)
    # the planner's reader of the checkpoint (numpy, no torch) predicts the same start
    light = LearnedStart.load(path)
    for a, b in zip(light.predict_warm_start(p), model.predict_warm_start(p), strict=True):
        assert np.abs(a - b).max() <= 1e-5 * max(1.0, np.abs(b).max())
    # the multiplier memory at a training sample's own parameters gives back its multipliers
    lam_g, lam_x = again.multipliers(p)
    train = data.part("train")
    scale = np.abs(train.lam_g[0]).max()
    assert np.abs(lam_g - train.lam_g[0]).max() <= 1e-5 * scale and lam_x.shape == train.lam_x[0].shape
    assert model.predict(np.array([np.nan, 0.0, 0.0])) is None  # non-finite input
    assert model.predict(np.array([3.0, 0.0, 0.0])) is None  # out of the family's range
    with torch.no_grad():
        for prm in again.net.parameters():
            prm.fill_(float("nan"))
    assert again.predict(p) is None  # non-finite output
    inits, fallback = initializations(again, data.part("train"), p)
    assert inits["learned"] is None and fallback["learned"] and not fallback["nearest"]  # heuristic, flagged
    train = data.part("train")
    near = nearest(train, train.params[1])
    assert all(np.array_equal(a, b) for a, b in zip(near, (train.w[1], train.lam_g[1], train.lam_x[1]), strict=True))


SLOW_FAMILIES = ("slope_trot", "rough", "gap", "stairs")
"""Their heuristic solves take 85-190 IPOPT iterations, Rough's NLP 35 s to build in a fresh cache
(a Gap member from the learned start is in the default suite,
`test_a_gap_member_is_planned_on_demand_from_the_learned_start`)."""


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_FAMILIES else n for n in sorted(FAMILIES)]
)
def test_the_shipped_checkpoints_fit_todays_nlp_and_start_the_planner(name):
    """A shipped checkpoint predicts a decision vector and multipliers of its family's NLP as it is
    built today (a change to the TO's rows or variables makes the checkpoints stale: retrain them,
    `wl-warmstart generate` then `train`), and the on-demand planner (`plan_with_fallback`, what
    `wl-plan` and `gym.make` with overrides use) starts the family's registered scenario from it, in
    fewer IPOPT iterations than the heuristic start takes, to a plan that passes the check."""
    from baselines.warmstart.inference import shipped_checkpoint

    model = WarmStartModel.load(shipped_checkpoint(name))
    fam = FAMILIES[name]
    scenario = SCENARIOS[fam.base]
    result = plan_with_fallback(scenario)
    assert result.stats["initial_guess"] == f"learned:{name}"
    w, lam_g, _ = model.predict_warm_start(fam.params_of(scenario))
    assert (w.size, lam_g.size) == (result.nlp.lbw.size, result.nlp.lbg.size) == (len(result.w), len(result.lam_g))
    heuristic = plan(scenario)
    assert result.stats["iterations"] < heuristic.stats["iterations"]


def test_the_nearest_predictor_starts_from_a_training_solution_and_its_own_multipliers(tiny, tmp_path):
    """``predictor="nearest"`` (the memory of motion, `inference.PREDICTORS`): at any goal the
    checkpoint's start is the nearest training member's solution with its own multipliers, a
    consistent primal-dual pair, through the torch-free reader too; off the family it falls back."""
    _, data, _, _ = tiny
    train = data.part("train")
    model, history = WarmStartModel.fit(train, data.part("val"), n_components=3, epochs=50, predictor="nearest")
    light = LearnedStart.load(model.save(tmp_path / "near.npz"))
    assert light.predictor == "nearest" and np.isfinite(history["predictor_val_loss"])
    p = train.params[2] + 0.01 * np.std(train.params, axis=0)  # closest to member 2
    w, lam_g, lam_x = light.predict_warm_start(p)
    assert np.array_equal(w, train.w[2])
    assert np.abs(lam_g - train.lam_g[2]).max() <= 1e-6 * np.abs(train.lam_g[2]).max()
    assert np.abs(lam_x - train.lam_x[2]).max() <= 1e-6 * max(1.0, np.abs(train.lam_x[2]).max())
    assert light.predict(np.array([3.0, 0.0, 0.0])) is None  # out of the family's range
    with pytest.raises(UnknownNameError, match="unknown predictor 'knn'; valid predictors are: mlp, nearest"):
        WarmStartModel.fit(train, data.part("val"), epochs=1, predictor="knn")
