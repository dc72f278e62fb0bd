"""The LQR reference of the figures balances the pendulum on the Pinocchio dynamics."""

from __future__ import annotations

import numpy as np

from framework.control.reference import lqr_reference
from framework.trainer import build
from tests.conftest import train_config


def test_lqr_reference_balances_the_pendulum_from_the_initial_state():
    env, _ = build(train_config("sim_time=10"))
    ref = lqr_reference(env, 1000)
    assert ref is not None and ref.failure_steps == []
    assert ref.obs[0].tolist() == [0.011, 0.001]
    assert np.abs(ref.obs[300:, 0]).max() < 1e-3  # settled within 3 s
    assert np.abs(ref.u).max() <= 5.0
