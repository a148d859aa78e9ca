"""Tests of analysis.taxonomy: the descriptors of Tables 4.1 and 4.2 and the thesis's
classifications (sections 6.1.2, 6.4.1, 7.1, 7.3.1, 8.2, 8.5.1; Tables 9.1 and 9.2)."""

from __future__ import annotations

from analysis.taxonomy import (
    FINDINGS,
    REWARDS,
    TASK_TAG_CATEGORIES,
    TASKS,
    RewardContinuity,
    RewardLocality,
    RewardRelation,
    RewardSource,
    RewardTime,
    TaskTag,
)


def test_table_4_1_vocabulary():
    assert len(TaskTag) == 20
    assert [tag for tags in TASK_TAG_CATEGORIES.values() for tag in tags] == list(TaskTag)
    assert TaskTag.COMP_INT.category == "Limited Resources"
    assert TaskTag.SENSOR_LIM.meaning == "world is partially observable"
    assert str(TaskTag.TIME_LIM) == "TIME_LIM"


def test_table_4_2_vocabulary():
    assert [d.name for d in RewardSource] == ["INTERNAL_SOURCE", "EXTERNAL_SOURCE", "COMB_SOURCE"]
    assert [d.name for d in RewardRelation] == ["PERFORMANCE", "HEURISTIC"]
    assert [d.name for d in RewardTime] == ["IMMEDIATE", "DELAYED"]
    assert [d.name for d in RewardLocality] == ["LOCAL", "GLOBAL", "COMB_LOCALITY"]
    assert [d.name for d in RewardContinuity] == ["DISCRETE", "CONTINUOUS"]


def test_foraging_classification_of_6_1_2():
    assert set(TASKS["foraging"].tags) == {
        "TIME_LIM", "RESOURCE_LIM", "OBJECT_BASED", "COMP_INT", "SINGLE_AGENT", "SENSOR_LIM",
    }  # fmt: skip
    assert TASKS["foraging"].describe().startswith("multi-foraging: TIME_LIM")


def test_table_9_2_classifications():
    table_9_2 = {
        "foraging": {
            "TIME_LIM", "RESOURCE_LIM", "OBJECT_BASED", "COMP_INT", "SINGLE_AGENT", "SENSOR_LIM",
        },
        "soccer_simplified": {
            "TIME_UNLIM", "OBJECT_BASED", "COMP_EXT", "COMP_INT", "MULTI_AGENT", "SENSOR_COMPLETE",
        },
        "soccer_robocup": {
            "TIME_LIM", "OBJECT_BASED", "COMP_EXT", "COMP_INT", "MULTI_AGENT", "SENSOR_COMPLETE",
        },
        "movement": {"TIME_MIN", "ROBOT_BASED", "MULTI_AGENT", "SENSOR_LIM"},
    }  # fmt: skip
    assert list(TASKS) == list(table_9_2)
    for key, tags in table_9_2.items():
        assert tags <= set(TASKS[key].tags), key
    assert set(TASKS["movement"].tags) - table_9_2["movement"] == {"MOVEMENT_TO"}  # 8.2


def test_tags_follow_table_4_1_order():
    order = list(TaskTag)
    for task in TASKS.values():
        positions = [order.index(tag) for tag in task.descriptors]
        assert positions == sorted(positions), task.key


def test_reward_classifications_of_table_9_1():
    table_9_1 = {
        ("foraging", "local"): "LOCAL PERFORMANCE DELAYED DISCRETE",
        ("foraging", "global"): "GLOBAL PERFORMANCE DELAYED DISCRETE",
        ("foraging", "shaped"): "LOCAL HEURISTIC IMMEDIATE DISCRETE",  # 6.4.1, see its note
        ("soccer", "local"): "LOCAL PERFORMANCE DELAYED DISCRETE",
        ("soccer", "global"): "GLOBAL PERFORMANCE DELAYED DISCRETE",
        ("soccer", "touch"): "COMB_LOCALITY PERFORMANCE DELAYED CONTINUOUS",
        ("movement", "local"): "LOCAL PERFORMANCE IMMEDIATE CONTINUOUS",
        ("movement", "global"): "GLOBAL PERFORMANCE IMMEDIATE CONTINUOUS",
    }
    assert set(REWARDS) == set(table_9_1)
    for key, words in table_9_1.items():
        reward = REWARDS[key]
        assert reward.source is RewardSource.INTERNAL_SOURCE
        assert set(reward.tags) == set(words.split()) | {"INTERNAL_SOURCE"}, key
        assert reward.symbol == f"R_{key[1]}"
    assert "CONTINUOUS" in REWARDS[("foraging", "shaped")].note


def test_reward_tags_and_description_are_printable():
    local = REWARDS[("foraging", "local")]
    assert local.tags == ("INTERNAL_SOURCE", "PERFORMANCE", "DELAYED", "LOCAL", "DISCRETE")
    assert local.describe() == (
        "R_local (foraging): INTERNAL_SOURCE PERFORMANCE DELAYED LOCAL DISCRETE "
        "(thesis 6.4.1, eq. 6.1)"
    )


def test_every_task_lists_known_rewards():
    for task in TASKS.values():
        assert task.rewards and all(key in REWARDS for key in task.rewards)
        assert task.fixed_strategies
    assert TASKS["soccer_robocup"].rewards == (("soccer", "touch"),)


def test_table_9_2_findings():
    assert set(FINDINGS) == set(TASKS)
    assert FINDINGS["foraging"].diversity_performance == "yes, negatively"
    assert FINDINGS["foraging"].best_rewards == ("R_local", "R_shaped")
    for key in ("soccer_simplified", "soccer_robocup", "movement"):
        assert FINDINGS[key].diversity_performance == "yes, positively"
    assert FINDINGS["movement"].best_rewards == ("R_global", "R_local")
    assert "-0.92" in FINDINGS["foraging"].describe()
    robocup = FINDINGS["soccer_robocup"].describe()
    assert robocup.startswith("soccer_robocup: diversity/performance correlated? yes, positively;")
    assert "best reward(s): R_global." in robocup
