"""data/action_space.py: what an agent feeds back as its previous action."""

import numpy as np

from robohorizon_nodes.data.action_space import as_replayed, to_policy, to_sim


def test_an_agents_previous_action_is_its_action_through_sim_units_and_back_not_the_raw_output():
    raw = np.array([[1.7, -0.3, np.nan, 0.3],      # xyz past the limit and NaN, a half-open gripper
                    [0.5, -2.0, 0.25, -0.01]], np.float32)
    replayed = as_replayed(raw, 0.02)
    np.testing.assert_array_equal(replayed, to_policy(to_sim(raw, 0.02), 0.02))
    np.testing.assert_array_equal(replayed[:, 3], [1.0, -1.0])   # the gripper the driver executed, exactly +-1
    np.testing.assert_allclose(replayed[:, :3], [[1.0, -0.3, 0.0], [0.5, -1.0, 0.25]], atol=1e-6)
    assert replayed.dtype == np.float32
