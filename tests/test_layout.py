"""The project's layout rules (`pipeline/__init__.py`, docs/architecture.md "Layout"): imports run
one way between the top-level packages and between the stages of `pipeline`, and no two modules
share a name unless they are the same task seen from different layers."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "learners", "analysis", "pipeline")

STAGE_RANK = {"contract": 0, "tasks": 0, "study": 1, "simulate": 2, "store": 3, "results": 4,
              "run": 5, "bench": 6, "cli": 6, "__main__": 6}
"""Rank of each part of `pipeline`: a module imports only parts of equal or lower rank."""

SAME_MEANING = {"foraging", "soccer", "movement", "tasks"}
"""One task's world, teams and table share the task's name across sim/, learners/, analysis/;
`sim.tasks` holds the tasks' worlds and `pipeline.tasks` the registry of those same tasks."""


def modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(p for p in parts if p != "__init__")] = path
    return out


def imported(path: Path, name: str) -> set[str]:
    """Every absolute module name `path` imports (relative imports resolved against `name`)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(name.split(".")[: -node.level] + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


def stage(module: str) -> str:
    return module.split(".")[1] if "." in module else "__init__"


def allowed(importer: str, target: str) -> bool:
    """`pipeline -> analysis, learners, sim`; `sim`, `learners` and `analysis` import none of the
    others, save `analysis.taxonomy` (plain data that tasks and rewards tag themselves with)."""
    top, other = importer.split(".")[0], target.split(".")[0]
    if other not in PACKAGES or other == top or top == "pipeline":
        return True
    return top != "analysis" and (target == "analysis" or target.startswith("analysis.taxonomy"))


def test_top_level_packages_import_one_way():
    wrong = [f"{name} imports {target}" for name, path in modules().items()
             for target in imported(path, name) if not allowed(name, target)]
    assert not wrong, wrong


def test_pipeline_stages_import_only_their_own_rank_or_lower():
    known = modules()
    wrong = []
    for name, path in known.items():
        if not name.startswith("pipeline.") or stage(name) not in STAGE_RANK:
            continue
        for target in imported(path, name):
            if target.startswith("pipeline.") and target in known:
                if STAGE_RANK[stage(target)] > STAGE_RANK[stage(name)]:
                    wrong.append(f"{name} imports {target}")
    assert not wrong, wrong
    assert {stage(n) for n in known if n.startswith("pipeline.")} <= set(STAGE_RANK)


def test_no_module_name_has_two_meanings():
    by_leaf: dict[str, list[str]] = {}
    for name in modules():
        leaf = name.rsplit(".", 1)[-1]
        if leaf not in PACKAGES and name.count(".") > 0:
            by_leaf.setdefault(leaf, []).append(name)
    shared = {leaf: names for leaf, names in by_leaf.items()
              if len(names) > 1 and leaf not in SAME_MEANING}
    assert not shared, shared
