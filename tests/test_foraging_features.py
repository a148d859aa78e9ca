"""Perceptual features of Table 6.2 on constructed scenes (docs/model.md section 3)."""

import numpy as np
import pytest

from sim.tasks import foraging
from tests.foraging_scenes import bit, scene

RED, BLUE = foraging.RED, foraging.BLUE


@pytest.mark.parametrize("dx, visible", [(2.99, True), (3.01, False)])
def test_vision_range(dx, visible):
    w = scene([(1.0, 1.0)], [(1.0 + dx, 1.0)], [RED])
    s = w.observe()[0, 0]
    assert bit(s, "red_visible") is visible
    assert bit(s, "red_visible_outside_homezone") is visible
    assert not bit(s, "blue_visible")


@pytest.mark.parametrize(
    "degrees, visible", [(44.0, True), (46.0, False), (-44.0, True), (-46.0, False)]
)
def test_field_of_view(degrees, visible):
    a = np.radians(degrees)
    w = scene([(2.0, 5.0)], [(2.0 + 2 * np.cos(a), 5.0 + 2 * np.sin(a))], [BLUE])
    assert bit(w.observe()[0, 0], "blue_visible") is visible


def test_field_of_view_follows_the_heading():
    w = scene([(2.0, 5.0)], [(2.0, 7.0)], [BLUE], headings=[np.pi / 2])
    assert bit(w.observe()[0, 0], "blue_visible")
    w = scene([(2.0, 5.0)], [(2.0, 7.0)], [BLUE], headings=[-np.pi / 2])
    assert not bit(w.observe()[0, 0], "blue_visible")


def test_visible_inside_the_home_zone_is_not_outside():
    w = scene([(5.0, 7.0)], [(5.0, 7.9)], [RED], headings=[np.pi / 2])
    s = w.observe()[0, 0]
    assert bit(s, "red_visible") and not bit(s, "red_visible_outside_homezone")
    assert bit(s, "close_to_homezone")


@pytest.mark.parametrize("dx, inside", [(2.9, True), (3.1, False)])
def test_close_to_homezone(dx, inside):
    assert bit(scene([(5.0 + dx, 5.0)]).observe()[0, 0], "close_to_homezone") is inside


@pytest.mark.parametrize("dy, near", [(0.7, True), (0.8, False)])
def test_close_to_each_bin(dy, near):
    p = foraging.ForagingParams()
    (rx, ry), (bx, by) = p.bins
    red = scene([(rx, ry + dy)]).observe()[0, 0]
    blue = scene([(bx, by - dy)]).observe()[0, 0]
    assert bit(red, "close_to_red_bin") is near and not bit(red, "close_to_blue_bin")
    assert bit(blue, "close_to_blue_bin") is near and not bit(blue, "close_to_red_bin")


def test_in_gripper_bits_after_a_capture():
    w = scene([(2.0, 2.0), (8.0, 8.0)], [(2.3, 2.0), (8.3, 8.0)], [RED, BLUE])
    behaviour = np.array([[foraging.ACQUIRE_RED, foraging.ACQUIRE_BLUE]])
    w.observe()
    ev = w.step(behaviour)
    assert ev.picked.tolist() == [[True, True]]
    s = w.observe()[0]
    assert bit(s[0], "red_in_gripper") and not bit(s[0], "blue_in_gripper")
    assert bit(s[1], "blue_in_gripper") and not bit(s[1], "red_in_gripper")
    assert not bit(s[0], "red_visible")  # a carried attractor is not seen on the floor


def test_state_packs_nine_bits_first_feature_most_significant():
    assert foraging.N_STATES == 512
    assert foraging.FEATURE_BIT["red_visible"] == 8
    assert foraging.FEATURE_BIT["close_to_blue_bin"] == 0
