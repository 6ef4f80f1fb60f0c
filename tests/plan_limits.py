"""A plan's stage limits and supports judged on its samples by finite differences (shared by
the tests of the planner's options)."""

from __future__ import annotations

import numpy as np

from microdex.mechanics.supports import support_gaps
from microdex.planning.plan import Plan


def assert_within_stages(p: Plan) -> None:
    """Finite differences of the commanded bases within the stages' speed and acceleration
    (the change of speed over the mean step, from and to rest at the ends), and every pair
    of supports apart at every sample."""
    st, t = p.scene.stages, p.samples.t
    q = p.samples.base.reshape(len(t), -1)
    dt = np.diff(t)
    assert (dt > 0).all()
    vel = np.diff(q, axis=0) / dt[:, None]
    assert np.abs(vel).max() <= st.velocity * (1 + 1e-6)
    padded = np.concatenate([np.zeros((1, q.shape[1])), vel, np.zeros((1, q.shape[1]))])
    mean = np.concatenate([[dt[0] / 2], (dt[1:] + dt[:-1]) / 2, [dt[-1] / 2]])
    assert (np.abs(np.diff(padded, axis=0)) / mean[:, None]).max() <= st.acceleration * (1 + 1e-6)
    assert support_gaps(p.scene.station, p.samples.base).min() > 0
