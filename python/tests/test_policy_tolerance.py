"""Policy.verify's tolerance, exercised on both sides of it: an error just above the tolerance is
refused and one just below is accepted, for the outputs check and for the actions check (a gross
error of 1e3 would show neither that a realistic error is caught nor that rounding is let pass)."""

from __future__ import annotations

import numpy as np
import pytest

import marlcpp

SMALL = {"trainer.episodes": 6, "trainer.eval_every": 0, "trainer.eval_episodes": 1, "trainer.progress": "none",
         "trainer.checkpoint_every": 0, "algo.network.hidden": [16]}
TOLERANCE = 1e-4  # Policy.verify's default


@pytest.fixture(scope="module")
def policy(repo, marl_binary, tmp_path_factory):
    run = marlcpp.train(repo / "configs/uavbs/proposed_cpu.toml", SMALL, out=tmp_path_factory.mktemp("tolerance") / "run")
    return marlcpp.load_policy(run)


def shifted_output(policy, relative_error):
    """The probe's output at one place moved by relative_error * (1 + |output|), the scale the
    check uses; answers the policy's probe outputs as they were."""
    original = policy.probe["outputs"].copy()
    step, agent, output = 0, 0, 0
    value = original[step, agent, output]
    policy.probe["outputs"][step, agent, output] = value + relative_error * (1.0 + abs(value))
    return original


@pytest.mark.parametrize("factor,refused", [(1.5, True), (0.5, False)])
def test_an_output_error_just_above_the_tolerance_is_refused_and_just_below_accepted(policy, factor, refused):
    original = shifted_output(policy, factor * TOLERANCE)
    try:
        if refused:
            with pytest.raises(ValueError, match=r"probe step 0, agent 0, output 0"):
                policy.verify(TOLERANCE)
        else:
            policy.verify(TOLERANCE)
    finally:
        policy.probe["outputs"] = original


def test_an_action_worse_by_just_more_than_the_tolerance_is_refused(policy):
    # The learner's action at one step replaced by the runner-up; the gap between them decides.
    outputs = policy.forward(policy.probe["observations"])
    legal = np.where(policy.probe["masks"].astype(bool), outputs, -np.inf)
    order = np.argsort(-legal, axis=-1)
    best, second = np.take_along_axis(legal, order[..., :1], -1)[..., 0], np.take_along_axis(legal, order[..., 1:2], -1)[..., 0]
    gap = (best - second) / (1.0 + np.abs(best))  # in units of the tolerance's scale
    # The narrowest gap well above the forward pass's rounding (about 1e-6 of the scale), so that
    # the outputs check passes at tolerances near it.
    candidates = np.where(np.isfinite(gap) & (gap > 1e-3), gap, np.inf)
    assert np.isfinite(candidates).any(), "no step has a runner-up action 1e-3 or more below the best"
    step, agent = np.unravel_index(np.argmin(candidates), gap.shape)
    original = policy.probe["actions"].copy()
    policy.probe["actions"][step, agent] = order[step, agent, 1]
    try:
        with pytest.raises(ValueError, match=rf"at probe step {step} agent {agent} the learner took action"):
            policy.verify(0.9 * gap[step, agent])
        policy.verify(1.1 * gap[step, agent])  # a near-tie within the tolerance is accepted
    finally:
        policy.probe["actions"] = original
