"""SoccerBots' own numbers, the reference of the `soccer_calibration` table (docs/model.md section
4).

Measured with TeamBots 2.0e run headless (the unmodified release, robocupng.dsc's noisy ball,
2-minute games, 50 ms steps); source: the oracle harness's reference/summary.txt, sections
(a) "SchemaDemo vs SchemaDemo" (SD_SD_noise_2min, 500 games) and (b, c) "X vs SchemaDemo"
(400 games each, 200 on either side). SchemaDemo is the control team's lineage (goalie and
forwards); SchemaDemoAllFwd is it with every player a forward.
"""

from __future__ import annotations

import math

SOURCE = "teambots/reference/summary.txt"

GAMES_SELF = 500
MINUTES_SELF = 1000.4
GOALS_SELF = 653
OWN_GOALS_SELF = 197
NIL_NIL_SELF = 142
STALL_PER_MINUTE = 5.225
SHOT_CLOCK_PER_MINUTE = 0.025
GAMES_AGAINST = 400


def _binomial_sem(k: int, n: int) -> float:
    p = k / n
    return math.sqrt(p * (1 - p) / n)


def _poisson_sem(rate_per_minute: float, minutes: float) -> float:
    return math.sqrt(rate_per_minute * minutes) / minutes


REFERENCE: dict[tuple[str, str], tuple[float, float, int]] = {
    ("control", "goals_per_minute_west"): (0.3299, 0.034 / 2.0008, GAMES_SELF),
    ("control", "goals_per_minute_east"): (0.3229, 0.033 / 2.0008, GAMES_SELF),
    ("control", "own_goal_share"): (OWN_GOALS_SELF / GOALS_SELF,
                                    _binomial_sem(OWN_GOALS_SELF, GOALS_SELF), GAMES_SELF),
    ("control", "nil_nil_share"): (NIL_NIL_SELF / GAMES_SELF,
                                   _binomial_sem(NIL_NIL_SELF, GAMES_SELF), GAMES_SELF),
    ("control", "stall_resets_per_minute"): (
        STALL_PER_MINUTE, _poisson_sem(STALL_PER_MINUTE, MINUTES_SELF), GAMES_SELF),
    ("control", "shot_clock_resets_per_minute"): (
        SHOT_CLOCK_PER_MINUTE, _poisson_sem(SHOT_CLOCK_PER_MINUTE, MINUTES_SELF), GAMES_SELF),
    ("all_forward", "difference_per_game"): (-1.160, 0.061, GAMES_AGAINST),
    ("brispec", "difference_per_game"): (0.285, 0.056, GAMES_AGAINST),
    ("dteam", "difference_per_game"): (0.225, 0.050, GAMES_AGAINST),
    ("kechze", "difference_per_game"): (-0.117, 0.047, GAMES_AGAINST),
}
"""(team against the control team, measure) -> (SoccerBots' value, its standard error, games).
The standard errors are summary.txt's where it gives one; for shares the binomial one, for the
reset rates the Poisson one of the count (summary.txt gives the rates only)."""
