"""docs/collision_diagnosis.py on an analytic scene: what lies at a contact point and whether
it was in view, checked against the box's known geometry."""

import math

import numpy as np

from sos_bench.raycast import RayCaster
from sos_bench.scenes.analytic import scene_from_boxes
from sos_bench.spec import DEFAULT_SPEC
from sos_bench.visibility import observable


def _low_box_scene():
    # a box 0.47 m high whose face is the plane x = 2.2
    return scene_from_boxes(
        "low-box", (0.0, 0.0), (4.0, 2.0), [((2.2, 0.5, 0.0), (2.6, 1.5, 0.47))]
    )


def test_obstacle_height_range_and_face_point(docs_script):
    script = docs_script("collision_diagnosis")
    caster = RayCaster.from_scene(_low_box_scene())
    low, high, face = script.obstacle(caster, 0.0, np.array([2.05, 1.0, 0.0]))
    assert math.isclose(low, 0.05) and math.isclose(high, 0.45)  # the rays at 0.05 m steps
    np.testing.assert_allclose(face, [2.19, 1.0, 0.45], atol=1e-6)
    # facing away, the side rays (up to 90 degrees) do not reach it
    low, high, face = script.obstacle(caster, 0.0, np.array([2.05, 1.0, math.pi]))
    assert math.isnan(low) and math.isnan(high) and np.isnan(face).all()


def test_a_low_obstacle_drops_out_of_view_near_it(docs_script):
    script = docs_script("collision_diagnosis")
    caster = RayCaster.from_scene(_low_box_scene())
    _, _, face = script.obstacle(caster, 0.0, np.array([2.05, 1.0, 0.0]))
    drop = DEFAULT_SPEC.camera_height - face[2]  # 0.8 m: out of the 45-degree half-FOV nearer
    poses = [
        [face[0] - drop - 0.05, 1.0, 0.0],  # just beyond: in view
        [face[0] - drop + 0.05, 1.0, 0.0],  # just inside: below the lowest ray
        [0.5, 1.0, math.pi],
    ]  # facing away
    assert observable(caster, poses, face, 0.0).tolist() == [True, False, False]


def test_a_side_graze_finds_the_obstacle_beside_the_robot(docs_script):
    # moving along +x beside the box's face y = 0.5, 0.12 m to the left: the robot's side hit it
    script = docs_script("collision_diagnosis")
    caster = RayCaster.from_scene(_low_box_scene())
    low, high, face = script.obstacle(caster, 0.0, np.array([2.4, 0.38, 0.0]))
    assert math.isclose(low, 0.05) and math.isclose(high, 0.45)
    np.testing.assert_allclose(face, [2.4, 0.49, 0.45], atol=1e-6)
