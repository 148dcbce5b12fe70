"""The inspection-tour environment (sos/InspectionTour-v1): its reward by hand and the goal of
each target."""

import math

import numpy as np
import pytest

from sos_bench.learn import rewards


def test_the_tour_reward_sums_the_target_terms_over_the_unseen_targets_by_hand():
    # the robot at the origin facing +x, moved 0.35 m along +x from (-0.35, 0); T_0 ahead at
    # (2, 0) with goal (3, 0), T_1 to the left at (0, 2) with goal (0, 3), T_2 behind
    targets = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, 1.0], [-2.0, 0.0, 1.0]])
    goals = np.array([[3.0, 0.0], [0.0, 3.0], [-3.0, 0.0]])
    prev, xy, history = [-0.35, 0.0], [0.0, 0.0], [[-0.35, 0.0], [-0.7, 0.0], [-1.05, 0.0]]
    terms = rewards.tour_reward_terms(prev, xy, 0.0, history, targets, goals, [True, True, True], 0)
    # orient: +0.2 (ahead), 0 (perpendicular), -1 (behind)
    assert terms["orient"] == pytest.approx(0.2 + 0.0 - 1.0)
    # nav: 2.5 x (3.35 - 3), 2.5 x (hypot(0.35, 3) - 3), 2.5 x (2.65 - 3)
    nav = 2.5 * (0.35 + (math.hypot(0.35, 3) - 3) - 0.35)
    assert terms["nav"] == pytest.approx(nav)
    # the target-independent terms once, whatever the number of targets
    assert terms["move"] == 0.0 and terms["exp"] == rewards.STEP_PENALTY
    assert terms["seen"] == 0.0
    # T_2 seen on this step: its terms drop out and the bonus comes once
    terms = rewards.tour_reward_terms(
        prev, xy, 0.0, history, targets, goals, [True, True, False], 1
    )
    assert terms["orient"] == pytest.approx(0.2)
    assert terms["nav"] == pytest.approx(2.5 * (0.35 + math.hypot(0.35, 3) - 3))
    assert terms["seen"] == rewards.TOUR_SEEN_BONUS == 5.0
    # two seen at once: twice the bonus; standing still: the movement penalty, once
    still = rewards.tour_reward_terms(
        xy, xy, 0.0, [xy, xy, xy], targets, goals, [True, False, False], 2
    )
    assert still["seen"] == 10.0 and still["move"] == rewards.MOVE_PENALTY and still["nav"] == 0
    with pytest.raises(ValueError, match="seen_now"):
        rewards.tour_seen_bonus(-1)


def test_one_target_left_is_the_inspection_reward_of_that_target():
    targets, goals = np.array([[2.0, 1.0, 0.5], [5.0, -1.0, 1.0]]), np.array([[1.5, 1], [4, -1]])
    args = ([0.1, 0.2], [0.3, 0.25], 0.4, [[0.1, 0.2], [0.0, 0.2], [0.0, 0.0]])
    tour = rewards.tour_reward_terms(*args, targets, goals, [False, True], 0)
    single = rewards.inspection_reward_terms(*args, targets[1, :2], goals[1])
    assert {k: tour[k] for k in single} == single and tour["seen"] == 0.0


def test_each_target_gets_the_goal_that_serves_it_on_the_tour():
    goals = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    # four targets in the order 2, 0, 3, 1; the second goal serves 0 and 3 at once
    order, first_seen = (2, 0, 3, 1), [2.0, 3.5, 1.0, 2.0]
    out = rewards.tour_target_goals(order, first_seen, goals)
    assert out.tolist() == [[2.0, 0.0], [3.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    with pytest.raises(ValueError, match="legs"):
        rewards.tour_target_goals(order, first_seen, goals[:2])
    with pytest.raises(ValueError, match="permutation"):
        rewards.tour_target_goals((0, 0, 1, 2), first_seen, goals)
