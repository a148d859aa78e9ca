"""Constructed foraging scenes for the tests: one world with a hand-placed layout."""

import numpy as np

from sim.tasks import foraging

DISC_BODY = {"capture": "disc", "max_steer": 0.0, "turret": "wheels", "max_turret": 0.0}
"""The body before TeamBots' gripper point, turn rates and turret: a capture disc round the
centre, instant turns, vision and gripper along the wheels (for tests of those readings)."""


def scene(
    starts,
    attractors=(),
    colours=(),
    obstacles=(),
    headings=None,
    outside_only=None,
    inside_only=None,
    blind_within=None,
    **params,
):
    """A one-world ForagingWorlds with robots at `starts` and attractors where given.

    obstacles: disc obstacles as (x, y, radius) rows; headings: optional robot headings in
    radians (default: all facing +x); outside_only, inside_only: optional (N,) bool, the robots
    that steer to and capture only attractors outside / inside the home zone (territorial roamers
    / sorter); blind_within: optional (N,), each robot does not see attractors this close to
    the homebase. Headings set both the wheels and the turret.
    """
    p = foraging.ForagingParams(**params)
    layout = foraging.Layout(
        np.array(obstacles, dtype=float).reshape(-1, 3),
        np.array(attractors, dtype=float).reshape(-1, 2),
        np.array(colours, dtype=np.int64),
        np.array(starts, dtype=float).reshape(-1, 2),
    )
    worlds = foraging.ForagingWorlds(
        p, [layout], [np.random.default_rng(0)], outside_only, inside_only, blind_within
    )
    if headings is not None:
        worlds.heading[:] = np.exp(1j * np.array(headings, dtype=float))[None, :]  # in place:
        # the compiled step and observe hold the arrays
        worlds.turret[:] = worlds.heading
    return worlds


def bit(state, name):
    """One named feature of a packed perceptual state."""
    return bool((int(state) >> foraging.FEATURE_BIT[name]) & 1)
