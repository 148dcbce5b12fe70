"""Surface targets (docs/spec.md section 16): the rule on hand-computed cases, the approach point,
the candidate set, the simulator's success test and observation, and schema v2."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from hand_made import hand_made_episode

from sos_bench.context import SceneContext
from sos_bench.episodes import (
    EPISODE_SCHEMA,
    Episode,
    EpisodeSetMetadata,
    read_episodes,
    write_episodes,
)
from sos_bench.episodes.schema import EPISODE_SCHEMA_V2, METADATA_KEY
from sos_bench.grid import compute_grid
from sos_bench.raycast import RayCaster
from sos_bench.scenes.analytic import room_walls, scene_from_boxes
from sos_bench.sim import EpisodeSim
from sos_bench.spec import DEFAULT_SPEC
from sos_bench.surface import (
    DEFAULT_SURFACE,
    SurfaceSpec,
    approach_point,
    reading_conditions,
    surface_faces,
)
from sos_bench.visibility import GEOMETRIC, VISIBILITY_RULES, candidate_set

EYE = DEFAULT_SPEC.camera_height  # 1.25 m: a gauge at this height is seen along a level ray
GAUGE = np.array([8.0, 3.0, EYE])  # on the inner face of the east wall of an 8 x 6 m room
NORMAL = np.array([-1.0, 0.0, 0.0])  # the face looks west, into the room
PILLAR = ((6.0, 2.85, 0.0), (6.3, 3.15, 2.5))


def room(pillar: bool):
    boxes = room_walls(0, 0, 8, 6) + ([PILLAR] if pillar else [])
    return scene_from_boxes(
        "gauge-room" + ("-pillar" if pillar else ""), (-0.1, -0.1), (8.1, 6.1), boxes
    )


@pytest.fixture(scope="module")
def open_room():
    return RayCaster.from_scene(room(False))


@pytest.fixture(scope="module")
def pillar_room():
    return RayCaster.from_scene(room(True))


def facing(xy):
    """The pose at xy facing the gauge."""
    return [xy[0], xy[1], math.atan2(GAUGE[1] - xy[1], GAUGE[0] - xy[0])]


def at_angle(degrees, distance=2.5):
    """The floor point `distance` m from the gauge, `degrees` off its normal (level ray)."""
    a = math.radians(degrees)
    return GAUGE[:2] + distance * np.array([-math.cos(a), math.sin(a)])


def seen(caster, poses, rule=GEOMETRIC):
    return rule.observable(caster, np.atleast_2d(poses), GAUGE, 0.0, DEFAULT_SPEC, NORMAL).tolist()


def test_a_wall_gauge_behind_a_pillar_is_blocked(open_room, pillar_room):
    pose = facing([5.5, 3.0])  # 2.5 m in front of the gauge, head on; the pillar is between
    assert seen(open_room, pose) == [True]
    assert seen(pillar_room, pose) == [False]
    # beside the pillar's shadow the same room sees it: the pillar blocks, nothing else does
    assert seen(pillar_room, facing(at_angle(40.0))) == [True]
    # ... and the point rule of the paper agrees that the line of sight is what is blocked
    assert GEOMETRIC.observable(pillar_room, [pose], GAUGE, 0.0).tolist() == [False]


def test_the_viewing_angle_limit_is_60_degrees(open_room):
    assert DEFAULT_SURFACE.max_view_angle_deg == 60.0
    assert seen(open_room, [facing(at_angle(59.0)), facing(at_angle(61.0))]) == [True, False]
    assert seen(open_room, [facing(at_angle(-59.0)), facing(at_angle(-61.0))]) == [True, False]
    # a point target at the same place is seen from both (any side counts)
    both = [facing(at_angle(59.0)), facing(at_angle(61.0))]
    assert GEOMETRIC.observable(open_room, both, GAUGE, 0.0).tolist() == [True, True]


def test_the_reading_range_is_3_m(open_room):
    assert DEFAULT_SURFACE.reading_range == 3.0
    near, far = facing([8.0 - 2.99, 3.0]), facing([8.0 - 3.01, 3.0])
    assert seen(open_room, [near, far]) == [True, False]
    # the range is the 3D distance: a gauge 1 m below the eye at 2.9 m floor distance is
    # sqrt(2.9^2 + 1) = 3.07 m away: not read, though a point target there is seen
    low = GAUGE - [0.0, 0.0, 1.0]
    pose = [[8.0 - 2.9, 3.0, 0.0]]
    assert GEOMETRIC.observable(open_room, pose, low, 0.0, DEFAULT_SPEC, NORMAL).tolist() == [False]
    assert GEOMETRIC.observable(open_room, pose, low, 0.0).tolist() == [True]


def test_the_back_of_a_face_is_never_read(open_room):
    # seen from behind the face's plane the viewing ray makes more than 90 degrees with n_T
    eye = [[9.0, 3.0, EYE]]
    assert reading_conditions(eye, GAUGE, NORMAL).tolist() == [False]
    assert reading_conditions([[7.0, 3.0, EYE]], GAUGE, NORMAL).tolist() == [True]


def test_the_image_rules_add_the_same_conditions(open_room):
    poses = [
        facing(at_angle(59.0)),
        facing(at_angle(61.0)),
        facing([8.0 - 2.99, 3.0]),
        facing([8.0 - 3.01, 3.0]),
    ]
    for rule in VISIBILITY_RULES.values():
        assert seen(open_room, poses, rule) == [True, False, True, False], rule.name


def test_a_zero_normal_is_a_point_target_bit_for_bit(open_room):
    rng = np.random.default_rng(3)
    poses = np.column_stack(
        [rng.uniform(0.2, 7.8, 200), rng.uniform(0.2, 5.8, 200), rng.uniform(-np.pi, np.pi, 200)]
    )
    for rule in VISIBILITY_RULES.values():
        point = rule.observable(open_room, poses, GAUGE - [0.5, 0, 0], 0.0)
        zero = rule.observable(
            open_room, poses, GAUGE - [0.5, 0, 0], 0.0, DEFAULT_SPEC, np.zeros(3)
        )
        assert point.tobytes() == zero.tobytes()


def test_the_candidate_set_holds_exactly_the_cells_that_read_the_gauge(open_room):
    scene = room(False)
    grid = compute_grid(scene)
    G = candidate_set(grid, open_room, GAUGE, normal=NORMAL)
    rows, cols = np.nonzero(grid.free)
    centres = grid.cell_centers(rows, cols)
    ray = np.column_stack([centres, np.full(len(centres), EYE)]) - GAUGE
    dist = np.linalg.norm(ray, axis=1)
    angle = np.degrees(np.arccos(np.clip(-ray[:, 0] / dist, -1, 1)))
    expected = (dist <= 3.0) & (angle <= 60.0)  # an empty room: nothing blocks the view
    assert np.array_equal(G[rows, cols], expected)
    assert candidate_set(grid, open_room, GAUGE).sum() > G.sum()  # a point target: any side


def test_the_approach_point_is_in_front_of_the_face():
    grid = compute_grid(room(False))
    a = approach_point(grid, GAUGE, NORMAL)
    assert a is not None and np.hypot(*(a - [7.0, 3.0])) <= grid.resolution  # 1 m in front
    # a face looking out of the building: nothing navigable in front of it
    assert approach_point(grid, [8.1, 3.0, 1.0], [1.0, 0.0, 0.0]) is None
    # a top (normal up): the nearest navigable cell to the point itself
    top = approach_point(grid, [4.0, 3.0, 0.75], [0.0, 0.0, 1.0])
    assert top is not None and np.hypot(*(top - [4.0, 3.0])) <= grid.resolution
    with pytest.raises(ValueError):
        SurfaceSpec(approach_tolerance=1.5)


def test_faces_are_sides_and_tops_within_the_height_band():
    table = ((3.0, 2.0, 0.0), (4.0, 3.0, 0.75))
    high = ((1.0, 1.0, 1.8), (2.0, 2.0, 2.0))  # a box wholly above the 1.5 m band
    faces = surface_faces(
        scene_from_boxes("t", (-0.1, -0.1), (8.1, 6.1), [*room_walls(0, 0, 8, 6), table, high])
    )
    n = faces.normals
    assert np.all((np.abs(n[:, 2]) < 1e-12) | (n[:, 2] == 1.0))  # no floor, no underside
    tops = faces.corners[n[:, 2] == 1.0]
    assert len(tops) == 2 and np.all(tops[:, :, 2] == 0.75)  # the table's top only
    assert np.all(faces.corners[:, :, 2].max(axis=1) >= 0.5)
    # walls (4 x 2 faces inside, 4 x 2 outside, 4 x 2 x 2 ends) + table sides (8) + top (2)
    assert len(faces) == 8 + 8 + 16 + 8 + 2


# --- the simulator ------------------------------------------------------------------------------


def surface_episode(start_xy, yaw, normal=NORMAL, kind="surface"):
    return hand_made_episode(
        start_xy,
        yaw,
        GAUGE,
        scene_id="gauge-room",
        visible_cell_count=1,
        euclidean_distance=1.0,
        target_kind=kind,
        target_normal=normal,
    )


@pytest.fixture(scope="module")
def context():
    return SceneContext.from_scene(room(False))


def test_the_simulator_succeeds_by_the_surface_rule(context):
    near = EpisodeSim(
        context, surface_episode([8.0 - 2.99, 3.0], 0.0), "cs", depth_resolution=(8, 8)
    )
    near.reset()
    assert near.outcome == "success"
    far = EpisodeSim(
        context, surface_episode([8.0 - 3.01, 3.0], 0.0), "cs", depth_resolution=(8, 8)
    )
    far.reset()
    assert far.outcome is None
    far.step([0.0, 0.1, 0.0])  # 0.035 m closer: 2.975 m
    assert far.outcome == "success"


def test_the_observation_gives_the_normal_in_the_body_frame(context):
    sim = EpisodeSim(
        context, surface_episode([4.0, 1.0], math.pi / 2), "cs", depth_resolution=(8, 8)
    )
    obs = sim.reset()
    # facing +y: forward is +y, left is -x; n_T = -x is to the robot's left
    np.testing.assert_allclose(obs["target_normal"], [0.0, 1.0, 0.0], atol=1e-12)
    point = Episode(
        **{
            **surface_episode([4.0, 1.0], 0.0).__dict__,
            "target_kind": "point",
            "target_normal": np.zeros(3),
        }
    )
    assert (
        EpisodeSim(context, point, "cs", depth_resolution=(8, 8)).reset()["target_normal"].tolist()
        == [0.0] * 3
    )


# --- schema v2 ----------------------------------------------------------------------------------


def metadata(version="1"):
    return EpisodeSetMetadata(
        spec=DEFAULT_SPEC,
        scenes={"gauge-room": {"source": "analytic:x", "sha256": "0" * 64}},
        schema_version=version,
    )


def test_surface_episodes_are_written_as_schema_v2_and_read_back(tmp_path):
    surface = surface_episode([5.0, 3.0], 0.0)
    path = tmp_path / "v2.parquet"
    write_episodes(path, [surface], metadata())
    assert pq.read_schema(path).remove_metadata() == EPISODE_SCHEMA_V2
    raw = json.loads(pq.read_schema(path).metadata[METADATA_KEY.encode()])
    assert raw["schema_version"] == "2"
    (back,), meta = read_episodes(path)
    assert back == surface and back.is_surface and meta.schema_version == "2"
    np.testing.assert_array_equal(back.target_normal, NORMAL)


def test_point_episodes_stay_schema_v1(tmp_path):
    surface = surface_episode([5.0, 3.0], 0.0)
    # a point target's Euclidean distance is the start's to the target on the floor (read checks)
    floor = float(np.hypot(*(np.asarray(GAUGE[:2]) - [5.0, 3.0])))
    point = Episode(
        **{
            **surface.__dict__,
            "target_kind": "point",
            "target_normal": np.zeros(3),
            "euclidean_distance": floor,
            "geodesic_distance": floor,
        }
    )
    path = tmp_path / "v1.parquet"
    write_episodes(path, [point], metadata())
    assert pq.read_schema(path).remove_metadata() == EPISODE_SCHEMA
    (back,), meta = read_episodes(path)
    assert meta.schema_version == "1" and back.target_kind == "point"
    assert back.surface_normal is None and back.target_normal.tolist() == [0.0] * 3
    with pytest.raises(ValueError, match="'2'"):
        write_episodes(tmp_path / "x.parquet", [point], metadata("2"))


def test_surface_fields_are_checked():
    with pytest.raises(ValueError, match="unit"):
        surface_episode([5.0, 3.0], 0.0, normal=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="target_kind"):
        surface_episode([5.0, 3.0], 0.0, kind="gauge")
    with pytest.raises(ValueError, match="point target"):
        surface_episode([5.0, 3.0], 0.0, kind="point")


def test_the_episode_picture_draws_a_surface_targets_normal():
    import matplotlib

    matplotlib.use("Agg")
    from sos_bench.episodes.sampling import EpisodeSampler, SamplingParameters
    from sos_bench.plots import NORMAL_ARROW, draw_episode, new_top_down_axes

    ctx = SceneContext.load("procedural:3", DEFAULT_SPEC)
    drawn = {}
    for kind in ("surface", "point"):
        sampler = EpisodeSampler(
            ctx.scene,
            ctx.grid,
            SamplingParameters(target_kind=kind),
            DEFAULT_SPEC,
            caster=ctx.caster,
        )
        episode = sampler.sample(f"procedural-3:{kind}", "val", 4)
        goal_set = candidate_set(
            ctx.grid,
            ctx.caster,
            episode.target_position,
            DEFAULT_SPEC,
            normal=episode.surface_normal,
        )
        _, ax = new_top_down_axes(ctx.grid, kind)
        draw_episode(ax, ctx.grid, episode, goal_set)
        drawn[kind] = (episode, {line.get_label(): line for line in ax.get_lines()})
    episode, lines = drawn["surface"]
    arrow = lines["target's face normal"].get_xydata()
    t, n = episode.target_position[:2], episode.target_normal[:2]
    assert np.allclose(arrow, [t, t + NORMAL_ARROW * n])
    assert "target's face normal" not in drawn["point"][1]
