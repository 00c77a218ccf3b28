"""What a run's ``run.json`` says across its starts: the inputs and settings it trains with now, and, under
``resumes``, each resumed start that changed them — the counters it resumed from and every changed value, old and
new.

A run is often continued with other settings (more env steps, another actor rate, another ``bc_scale``); the
checkpoint's learner then trains on under the new ones, so run.json's top level follows them (readers such as
`robohorizon eval` take the settings the checkpoint was trained under last), and the history keeps what the earlier
segments ran with. Resumes that change nothing leave the file as it was.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from robohorizon_nodes.data.atomic import atomic_write_text

# the keys a resume may change; task, agent, mode and the agent config's name are refused earlier (cli/train.py)
TRACKED = ("preset", "mae", "demos", "config", "agent_config", "reward_variant")


def _flat(value: Any, prefix: str) -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out |= _flat(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    return {prefix: value}


def changes(saved: dict, current: dict) -> dict[str, list]:
    """{dotted key: [old, new]} for every tracked value that differs (a key present on one side only: None on the
    other), e.g. ``config.steps: [0, 8000]``, ``agent_config.overrides.agent.bc_scale: [1000, 10]``."""
    old = _flat({k: saved.get(k) for k in TRACKED}, "")
    new = _flat({k: current.get(k) for k in TRACKED}, "")
    return {k: [old.get(k), new.get(k)] for k in sorted(set(old) | set(new))
            if json.dumps(old.get(k)) != json.dumps(new.get(k))}


def record_resume(run_dir: str | Path, saved: dict, current: dict, at: dict | None) -> dict[str, list]:
    """Rewrite ``run_dir``/run.json for a resumed start with ``current``'s settings when they differ from
    ``saved`` (the file's contents): its top level takes ``current``'s values, its ``resumes`` list gains
    {at, changed}, ``at`` the counters resumed from (None where unknown). Returns the changes ({} writes nothing)."""
    changed = changes(saved, current)
    if changed:
        record = dict(saved, **{k: current[k] for k in TRACKED if k in current})
        record["resumes"] = list(saved.get("resumes", [])) + [{"at": at, "changed": changed}]
        atomic_write_text(Path(run_dir) / "run.json", json.dumps(record, indent=1))
    return changed


def describe(changed: dict[str, list], limit: int = 6) -> str:
    """One line for the console: ``config.steps 0 -> 8000, agent_config.overrides.agent.bc_scale 1000 -> 10``."""
    items = [f"{k} {json.dumps(o)} -> {json.dumps(n)}" for k, (o, n) in changed.items()]
    more = f", and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more
