"""The contingency MPC: a second stage chosen per forecast sample."""

from __future__ import annotations

import numpy as np
import pytest

from agents.planners import MpcParams, MpcPlanner, mpc_params
from agents.planners.mpc import candidate_paths

# one first velocity each way along x (and standing still), the same candidates for the second stage
_FAN = {"speeds": (1.0,), "headings": 2, "second_speeds": (1.0,), "second_headings": 2}


def _fake_contact(times: np.ndarray):
    """A contact function that returns ``times`` (C * C2, K, S) [s] whatever it is given."""

    def contact(paths, knots, valid, dt, reach):
        assert paths.shape[0] == times.shape[0]
        return times.copy()

    return contact


def test_switch_steps_hold_the_first_velocity():
    p = MpcParams(**_FAN, horizon_steps=4, switch_steps=2)
    first, paths, second = candidate_paths(p, 1.0, 0.4)
    assert first.shape == (9, 2) and paths.shape == (9, 5, 2)
    # row 1 * 3 + 2: forward (1, 0) for 0.8 s, then back (-1, 0)
    np.testing.assert_allclose(first[5], [1.0, 0.0])
    np.testing.assert_allclose(second[5], [-1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(paths[5, :, 0], [0.0, 0.4, 0.8, 0.4, 0.0], atol=1e-12)


def test_contingency_takes_the_best_branch_per_sample_known_answer():
    """Forward: sample 0 is escaped by branch 0 only, sample 1 by branch 1 only. No single branch
    escapes both (the plain two-stage planner finds every forward path infeasible), but with
    contingency every sample has its way out: chance 0, risk 0, and the robot goes forward.
    Standing still meets both samples before the switch: no branch helps (chance 1)."""
    inf = np.inf
    times = np.full((3, 3, 1, 2), inf)  # (first, second, K=1, S=2)
    times[0] = 0.2  # standing still: contact at 0.2 s on every branch, both samples
    times[1, 0] = [inf, 1.0]
    times[1, 1] = [1.0, inf]
    times[1, 2] = [1.0, 1.0]
    p = MpcParams(**_FAN, horizon_steps=6, switch_steps=2, contingency=True, risk_tau=2.0)
    planner = MpcPlanner(p, 0.3, 0.3, 1.0, contact=_fake_contact(times.reshape(9, 1, 2)))
    knots, valid = np.zeros((1, 7, 2, 2)), np.ones((1, 7), dtype=bool)
    v = planner.plan(np.array([5.0, 0.0]), knots, valid)
    np.testing.assert_allclose(v, [1.0, 0.0])
    s = planner.last_scores
    np.testing.assert_allclose(s["chance"], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(s["risk"], [np.exp(-0.1), 0.0, 0.0])
    np.testing.assert_allclose(s["time_to_contact"], [0.2, 2.4, 2.4])  # capped at 6 x 0.4 s
    assert planner.velocities.shape == (3, 2) and planner.last_choice == 1
    # the plain two-stage planner on the same contacts: no forward path is feasible
    plain = MpcPlanner(MpcParams(**_FAN, horizon_steps=6, switch_steps=2, risk_tau=2.0), 0.3, 0.3,
                       1.0, contact=_fake_contact(times.reshape(9, 1, 2)))
    v = plain.plan(np.array([5.0, 0.0]), knots, valid)
    assert not plain.last_scores["feasible"][3:6].any() and v[0] <= 0.0


def test_contingency_with_one_sample_is_the_best_branch_of_the_plain_planner():
    """With one sample per pedestrian, knowing the sample is knowing the future: the contingency
    risk, chance and time to contact of a first velocity are the best of its branches' values in
    the plain two-stage planner (real contact geometry, random crowds)."""
    rng = np.random.default_rng(5)
    settings = {"speeds": (0.5, 1.0), "headings": 8, "second_speeds": (0.5, 1.0), "second_headings": 8,
                "switch_steps": 2, "horizon_steps": 8}
    rec = MpcPlanner(MpcParams(**settings, contingency=True), 0.3, 0.3, 1.2)
    plain = MpcPlanner(MpcParams(**settings), 0.3, 0.3, 1.2)
    n_second = len(rec.second)
    for _ in range(5):
        start = rng.uniform(-2.5, 2.5, (12, 1, 1, 2))
        start = start[np.linalg.norm(start[:, 0, 0], axis=1) > 0.8]  # nobody touching now
        knots = start + np.cumsum(rng.normal(0, 0.4, (len(start), 9, 1, 2)), axis=1)
        knots[:, 0] = start[:, 0]
        valid = np.ones(knots.shape[:2], dtype=bool)
        goal = np.array([6.0, 0.0])
        rec.plan(goal, knots, valid)
        plain.plan(goal, knots, valid)
        r, q = rec.last_scores, plain.last_scores
        for key, best in [("risk", np.min), ("chance", np.min), ("time_to_contact", np.max)]:
            np.testing.assert_allclose(r[key], best(q[key].reshape(-1, n_second), axis=1), atol=1e-12)
        assert np.ptp(r["risk"]) > 0  # the crowd matters


def test_contingency_is_the_planner_of_a_spec_and_bad_settings_are_named():
    from agents.specs import mpc_settings, policy_label

    spec = "mpc:constant_velocity@second_speeds=[0.5,1.0],contingency=true,switch_steps=2"
    assert mpc_settings(spec) == {"second_speeds": [0.5, 1.0], "contingency": True, "switch_steps": 2}
    assert mpc_params(mpc_settings(spec)) == MpcParams(second_speeds=(0.5, 1.0), contingency=True,
                                                      switch_steps=2)
    assert "contingency True" in policy_label(spec)
    for bad, match in [({"contingency": 1}, "opt.contingency: expected bool"),
                       ({"contingency": True}, "contingency: needs a second stage"),
                       ({"second_speeds": [1.0], "switch_steps": 12}, "switch_steps: must be <"),
                       ({"switch_steps": 0}, "switch_steps: must be >= 1")]:
        with pytest.raises(ValueError, match=match):
            mpc_params(bad, "opt")


def test_the_contingency_preset_by_name():
    """``@contingency`` is the preset's settings; later items override them; the label names it."""
    from agents.planners.mpc import PRESETS
    from agents.specs import mpc_settings, policy_label
    from agents.specs import planner_settings as parse_planner_set

    assert mpc_params(mpc_settings("mpc:social_implicit@contingency")) == MpcParams(**PRESETS["contingency"])
    both = mpc_params(mpc_settings("mpc:social_implicit@contingency,switch_steps=2"))
    assert both.contingency and both.switch_steps == 2
    assert policy_label("mpc:social_implicit@contingency,switch_steps=2") == (
        "MPC (social_implicit, contingency, switch_steps 2)")
    assert parse_planner_set(["contingency"]) == mpc_settings("mpc:static@contingency")
    with pytest.raises(ValueError, match="or a preset"):
        parse_planner_set(["contingency_please"])
    for bad in ("mpc:static@second_speeds=[0.5,1.0", "mpc:static@second_speeds=0.5]"):
        with pytest.raises(ValueError, match="unbalanced brackets"):
            mpc_settings(bad)
