"""Training rewards as plain functions (paper Table II; habitat's PointNav reward).

Inspection (the paper's method), at step k with positions p (world xy):
  terminal:  r_T = +10 on success, -10 on collision or timeout (both end the episode);
  otherwise  r_orient + r_nav + r_move + r_exp, with
    r_orient = 0.2 (d~ . n) if d~ . n > 0 else (d~ . n), d~ the unit vector from p_k to T,
               n the heading (cos yaw, sin yaw);
    r_nav    = 2.5 (||p_{k-1} - G_opt|| - ||p_k - G_opt||);
    r_move   = -0.5 if max_{j=1,2,3} ||p_k - p_{k-j}|| < s_max / 4 else 0 (positions before
               the start count as the start);
    r_exp    = -0.05.
PointNav (the DD-PPO-style baseline): habitat's PointNav reward (progress 1 per metre, slack
-0.01, success 2.5) scaled by 4, so that its success bonus is the +10 of Table II: terminal +10
on reaching within 0.2 m of T, -10 on collision or timeout; otherwise 4 (d_{k-1} - d_k) - 0.04,
d the geodesic distance to T. (Unscaled, the progress term was too weak against the -10 of the
timeout: a run with it made no progress in 140k steps.)
Optional, for either task (not in the paper nor in habitat): a collision penalty, minus
``collision_penalty`` on every non-terminal step that the simulator cut short (train's
``collision_penalty``; 0 by default, the rewards above unchanged).
Inspection tours (``sos/InspectionTour-v1``, docs/spec.md section 14): a step's reward is the
inspection reward's target terms summed over the targets still unseen after the step, each
target k with its own T_k and its own goal g_k (the goal that serves it on the optimal tour,
``tour_target_goals``), plus the target-independent terms once, plus a bonus per target seen
on the step:
  r = sum_{k unseen} (r_orient(T_k) + r_nav(g_k)) + r_move + r_exp + B * (targets seen now),
  B = TOUR_SEEN_BONUS = +5; the episode ends with r_T (+10 once every target is seen, -10 on a
  collision or timeout) plus B for each target seen on that step. With one target left this is
  the inspection reward of that target (its g_k in place of G_opt).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..modes import Outcome
from ..sim import S_MAX

SUCCESS_REWARD = 10.0
FAILURE_REWARD = -10.0
ORIENT_POSITIVE_SCALE = 0.2
NAV_SCALE = 2.5
MOVE_PENALTY = -0.5
STEP_PENALTY = -0.05
POINTNAV_SCALE = 4.0  # habitat's success bonus 2.5 -> our 10
POINTNAV_SLACK = -0.01 * POINTNAV_SCALE
POINTNAV_SUCCESS_RADIUS = 0.2
TOUR_SEEN_BONUS = 5.0
"""The tour reward's bonus for each target seen (the success reward's half: a tour of K targets
pays 5 K + 10 for seeing them all, and a timeout after seeing some is better than none)."""


def terminal_reward(outcome: Outcome) -> float:
    return SUCCESS_REWARD if outcome == Outcome.SUCCESS else FAILURE_REWARD


def orientation_reward(xy: npt.ArrayLike, yaw: float, target_xy: npt.ArrayLike) -> float:
    d = np.asarray(target_xy, float) - np.asarray(xy, float)
    norm = float(np.hypot(*d))
    if norm == 0.0:
        return 0.0
    dot = float((d[0] * math.cos(yaw) + d[1] * math.sin(yaw)) / norm)
    return ORIENT_POSITIVE_SCALE * dot if dot > 0 else dot


def navigation_reward(prev_xy: npt.ArrayLike, xy: npt.ArrayLike, goal_xy: npt.ArrayLike) -> float:
    g = np.asarray(goal_xy, float)
    return NAV_SCALE * (
        float(np.hypot(*(np.asarray(prev_xy, float) - g)))
        - float(np.hypot(*(np.asarray(xy, float) - g)))
    )


def movement_penalty(xy: npt.ArrayLike, previous_xy: npt.ArrayLike) -> float:
    """previous_xy: [3, 2], the positions 1, 2 and 3 steps ago."""
    disp = np.hypot(*(np.asarray(previous_xy, float) - np.asarray(xy, float)).T)
    return MOVE_PENALTY if float(disp.max()) < S_MAX / 4 else 0.0


def inspection_reward_terms(
    prev_xy: npt.ArrayLike,
    xy: npt.ArrayLike,
    yaw: float,
    previous_xy: npt.ArrayLike,
    target_xy: npt.ArrayLike,
    goal_xy: npt.ArrayLike,
) -> dict:
    """The dense terms of a non-terminal step (their sum is the reward)."""
    return {
        "orient": orientation_reward(xy, yaw, target_xy),
        "nav": navigation_reward(prev_xy, xy, goal_xy),
        "move": movement_penalty(xy, previous_xy),
        "exp": STEP_PENALTY,
    }


def pointnav_step_reward(prev_distance: float, distance: float) -> float:
    return POINTNAV_SCALE * float(prev_distance - distance) + POINTNAV_SLACK


def checked_collision_penalty(penalty: float) -> float:
    """``penalty`` as a float; ValueError unless it is finite and >= 0."""
    if not (math.isfinite(penalty) and penalty >= 0):
        raise ValueError(f"collision_penalty must be >= 0, got {penalty!r}")
    return float(penalty)


def collision_term(collided: bool, penalty: float) -> float:
    """The collision penalty of one non-terminal step (penalty >= 0; 0 when not collided)."""
    return -float(penalty) if collided else 0.0


def tour_target_goals(
    order: npt.ArrayLike, first_seen: npt.ArrayLike, goals: npt.ArrayLike
) -> np.ndarray:
    """float64 [K, 2]: the goal that serves each target (input order) on a tour, from the
    tour's ``order`` (targets in the order served), ``first_seen`` (per target, the arc length
    of the goal that serves it) and ``goals`` [L, 2] (one per leg, in order): the targets of
    the order are grouped into legs by equal first-seen lengths (one goal may serve several).
    ValueError when the groups are not one per goal."""
    perm = [int(k) for k in np.asarray(order).reshape(-1)]
    seen = np.asarray(first_seen, np.float64).reshape(-1)
    points = np.asarray(goals, np.float64).reshape(-1, 2)
    if sorted(perm) != list(range(len(seen))):
        raise ValueError(f"order {perm} is not a permutation of the {len(seen)} targets")
    out = np.zeros((len(perm), 2))
    leg = -1
    for i, k in enumerate(perm):
        if i == 0 or seen[k] != seen[perm[i - 1]]:
            leg += 1
        if leg >= len(points):
            break
        out[k] = points[leg]
    if leg != len(points) - 1:
        raise ValueError(
            f"the first-seen lengths of the order give {leg + 1} legs, the tour has "
            f"{len(points)} goals"
        )
    return out


def tour_reward_terms(
    prev_xy: npt.ArrayLike,
    xy: npt.ArrayLike,
    yaw: float,
    previous_xy: npt.ArrayLike,
    targets_xy: npt.ArrayLike,
    goals_xy: npt.ArrayLike,
    unseen: npt.ArrayLike,
    seen_now: int,
) -> dict:
    """The terms of a non-terminal tour step (their sum is the reward): the inspection
    terms of every target still unseen (``unseen``: bool [K], after the step) toward its
    T_k (``targets_xy`` [K, 2+]) and its goal g_k (``goals_xy`` [K, 2]), summed; the
    target-independent terms once; ``seen_now`` (targets seen on this step) times the bonus."""
    mask = np.asarray(unseen, bool).reshape(-1)
    targets = np.asarray(targets_xy, np.float64).reshape(len(mask), -1)[:, :2]
    goals = np.asarray(goals_xy, np.float64).reshape(len(mask), 2)
    return {
        "orient": float(sum(orientation_reward(xy, yaw, targets[k]) for k in np.flatnonzero(mask))),
        "nav": float(sum(navigation_reward(prev_xy, xy, goals[k]) for k in np.flatnonzero(mask))),
        "move": movement_penalty(xy, previous_xy),
        "exp": STEP_PENALTY,
        "seen": tour_seen_bonus(seen_now),
    }


def tour_seen_bonus(seen_now: int) -> float:
    """The bonus of a step on which ``seen_now`` targets were seen (terminal steps too)."""
    if seen_now < 0:
        raise ValueError(f"seen_now must be >= 0, got {seen_now!r}")
    return TOUR_SEEN_BONUS * int(seen_now)
