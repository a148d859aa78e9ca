"""sim.chipmunk: compiled Chipmunk access is checked against pymunk before any world uses it."""

import numpy as np
import pymunk
import pytest

from sim import chipmunk
from sim.tasks import soccer


def test_layout_check_fails_loudly_on_wrong_offsets(monkeypatch):
    monkeypatch.setattr(chipmunk, "_checked", False)
    monkeypatch.setattr(chipmunk, "BODY_V", chipmunk.BODY_V + 2)  # cpBody's force, not velocity
    with pytest.raises(RuntimeError, match="p and v are not at doubles"):
        chipmunk.check_layout()
    monkeypatch.setattr(chipmunk, "BODY_V", chipmunk.BODY_V - 2)
    monkeypatch.setattr(chipmunk, "ARBITER_BODIES", chipmunk.ARBITER_BODIES - 2)  # its shapes
    with pytest.raises(RuntimeError, match="cpArbiter's bodies"):
        chipmunk.check_layout()


def test_the_compiled_ball_decelerates_at_a_constant_rate_up_to_its_top_speed():
    """7.1: rolling friction as a constant deceleration; the ball never beats its top speed."""
    space = pymunk.Space()
    ball = pymunk.Body(0.05, float("inf"))
    space.add(ball, pymunk.Circle(ball, 0.02))
    chipmunk.set_velocity_func(ball, soccer._rolling(0.1, 0.5))
    ball.velocity = (0.3, -0.4)  # 0.5 m/s
    speeds = []
    for _ in range(10):
        space.step(0.1)
        speeds.append(np.hypot(*ball.velocity))
    assert np.allclose(np.diff(speeds), -0.01, atol=1e-12)  # 0.1 m/s^2 x 0.1 s a step
    assert np.allclose(np.array(ball.velocity) / speeds[-1], (0.6, -0.8))  # direction kept
    ball.velocity = (2.0, 0.0)
    space.step(0.1)
    assert ball.velocity.x == pytest.approx(0.5)  # capped
    ball.velocity = (0.004, 0.0)
    space.step(0.1)
    assert ball.velocity.x == 0.0  # stops, never reverses
