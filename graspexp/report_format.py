"""The report's Markdown building blocks (graspexp/report_md.py and its sections): intervals,
shares, reason lists and tables as text, and the objects the report reads (their symmetries and
resting poses), loaded once per report into its `models` cache."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from graspexp.findings import wilson
from graspexp.objects import load_object
from graspexp.stable_poses import stable_poses

__all__ = [
    "axis_text",
    "ci_text",
    "model_of",
    "note_sources",
    "pct",
    "reasons_text",
    "stable_of",
    "symmetries_of",
    "table_md",
]


def ci_text(k: int, n: int) -> str:
    w = wilson(k, n)
    return "–" if w is None else f"[{w[0]:.2f}, {w[1]:.2f}]"


def pct(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}%" if n else "–"


def reasons_text(reasons: Mapping[str, int], limit: int = 4) -> str:
    total = sum(reasons.values())
    if not total:
        return "–"
    items = sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))
    text = ", ".join(f"{k} {v} ({pct(v, total)})" for k, v in items[:limit])
    rest = sum(v for _, v in items[limit:])
    return text + (f", other {rest}" if rest else "")


def table_md(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def axis_text(v: np.ndarray) -> str:
    """'+z', '-y' for a unit vector along an axis, else its rounded components."""
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) > 0.99:
        return ("+" if v[k] > 0 else "-") + "xyz"[k]
    return "(" + ", ".join(f"{c:.2f}" for c in v) + ")"


def model_of(obj: str, models: dict):
    """The ObjectModel named `obj`, loaded once into `models` from its source (a user's YAML
    path, noted as models[("source", obj)] by `note_sources`), else from configs/objects/."""
    if obj not in models:
        models[obj] = load_object(models.get(("source", obj), obj))
    return models[obj]


def note_sources(runs: dict, models: dict) -> dict:
    """Note in `models` what loads each object of `runs` ({object: {row: RunData}}): the
    `object_config` of its logs' headers (a user's object), if any; `models`."""
    for obj, by in runs.items():
        for rd in by.values():
            source = (rd.header or {}).get("object_config")
            if source:
                models[("source", obj)] = source
    return models


def symmetries_of(obj: str, models: dict) -> tuple[np.ndarray, ...]:
    return model_of(obj, models).symmetries


def stable_of(obj: str, models: dict) -> list:
    key = ("stable", obj)
    if key not in models:
        symmetries_of(obj, models)
        models[key] = stable_poses(models[obj])
    return models[key]
