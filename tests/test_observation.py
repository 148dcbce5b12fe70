"""The observation contract is one declaration: the simulator, the Gymnasium space and the spec."""

from pathlib import Path

import numpy as np

from sos_bench.context import SceneContext
from sos_bench.observation import FIELDS, KEYS, array_form, spec_table
from sos_bench.scenes.analytic import empty_room
from sos_bench.sim import make_observation

SPEC = Path(__file__).resolve().parents[1] / "docs" / "spec.md"


def test_the_spec_table_is_the_contract():
    assert spec_table() in SPEC.read_text()


def test_the_simulator_and_the_gymnasium_space_follow_the_contract():
    from sos_bench.learn.envs import observation_space

    context = SceneContext.from_scene(empty_room())
    obs = make_observation(
        context.camera(24, 32), [1.0, 1.5, 0.3], [3.0, 2.0, 1.0], np.zeros((3, 3)), 4
    )
    assert tuple(obs) == KEYS
    space = observation_space((24, 32), 10.0, 100)
    assert sorted(space.spaces) == sorted(KEYS)  # gymnasium sorts a Dict space's keys
    assert space.contains(array_form(obs))
    for field in FIELDS:
        box = space[field.key]
        assert box.dtype == np.dtype(field.dtype) and box.shape == field.array_shape((24, 32))
        if field.scalar:
            assert np.ndim(obs[field.key]) == 0
        else:
            assert obs[field.key].dtype == np.dtype(field.dtype)
    assert space["prev_actions"].low[:, 2].tolist() == [-1.0] * 3
    assert space["depth"].high.max() == 10.0 and space["step"].high[0] == 100
