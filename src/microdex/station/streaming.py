"""Setpoint laws for host-timed streaming to closed-loop positioners.

A SmarAct closed-loop move brakes to rest at its target, so a stream of targets one
period apart cannot follow a plan that cruises at speed: each move would brake early.
The *feed-forward* law sends, every period, the plan's next turning point (where the axis
stops or reverses) as the target and the speed the axis must hold this period as the
speed limit: plan speed plus a proportional correction of the measured error. The
controller then cruises at the commanded speed and brakes, by itself, only where the plan
does. The *position* law (target = plan one period ahead, fixed speed) is kept for slow
plans and comparison.
"""

from __future__ import annotations

import numpy as np

MIN_SPEED = 1e-6
"""Smallest speed limit sent (m/s): SmarAct reads 0 as 'no limit'."""


def turning_points(plan: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """For each tick interval k and axis, the tick index where the plan's run of motion in
    the current direction ends (rest or reversal). `plan` is (n+1, axes)."""
    step = np.diff(plan, axis=0)
    sign = np.where(np.abs(step) <= eps, 0, np.sign(step)).astype(int)
    n = sign.shape[0]
    turn = np.empty_like(sign)
    turn[-1] = n
    for j in range(n - 2, -1, -1):
        same = (sign[j] == sign[j + 1]) & (sign[j] != 0)
        turn[j] = np.where(same, turn[j + 1], j + 1)
    return turn


def feedforward(plan: np.ndarray, turn: np.ndarray, k: int, measured: np.ndarray,
                period: float, vmax: np.ndarray, amax: np.ndarray | None = None,
                previous_speed: np.ndarray | None = None, gain_time: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Targets and speed limits for tick k: (axes,), (axes,).

    speed = clip(direction · (v_plan + (plan_k − measured) / T), MIN_SPEED, vmax) with
    T = `gain_time` (default 4 periods), direction towards the target. With `amax`, the
    target is brought closer than the turning point to v·2P + v²/(2 amax) (v the larger of
    this and the previous speed): far enough that the axis never brakes early, near enough
    that an axis cut off from the host (no keep-alive) overruns the plan by at most that.
    The target is never short of the plan's next setpoint, plan_{k+1}: the measured
    position carries the stage's own positioning error e, and a target measured + h short
    of it would settle at it + e, compounding the error (a resting axis with h = |e| / 2
    came to rest near plan + 2 e).
    """
    t_c = gain_time if gain_time is not None else 4 * period
    cols = np.arange(plan.shape[1])
    target = plan[turn[k], cols]
    v_des = (plan[k + 1] - plan[k]) / period + (plan[k] - measured) / t_c
    if amax is not None:
        moving = np.sign(plan[k] - plan[k - 1]) if k else np.zeros_like(v_des)
        v0 = moving * (previous_speed if previous_speed is not None else np.abs(v_des))
        v_des = ramped_speed(v_des, v0, period, amax)
    direction = np.sign(target - measured)
    speed = np.clip(direction * v_des, MIN_SPEED, vmax)
    if amax is not None:
        v = speed if previous_speed is None else np.maximum(speed, previous_speed)
        horizon = v * 2 * period + v * v / (2 * amax) + 1e-9
        reach = np.maximum(horizon, direction * (plan[k + 1] - measured))
        target = measured + direction * np.minimum(np.abs(target - measured), reach)
    return target, speed


def ramped_speed(v_des: np.ndarray, v0: np.ndarray, period: float, amax: np.ndarray
                 ) -> np.ndarray:
    """The speed v (signed) whose move, ramping from v0 to v at `amax` and then holding v,
    covers v_des * period in one period: v = v0 + u with u |u| / (2 amax) - u P + r = 0,
    r = (v_des - v0) P (the distance a step change of speed would add). A speed command
    of v_des itself leaves (v_des - v0)^2 / (2 amax) behind at each change: through a plan's
    braking at 0.9 amax, 0.4 µm a 10 ms tick, held as a lead of ~1.6 µm by the correction.
    A change that needs more than amax for the whole period is ramped over it all."""
    ap = amax * period
    r = (v_des - v0) * period
    grow = ap - np.sqrt(np.maximum(ap * ap - 2 * amax * r, 0.0))
    shrink = -ap + np.sqrt(np.maximum(ap * ap + 2 * amax * r, 0.0))
    return v0 + np.where(r >= 0, grow, shrink)
