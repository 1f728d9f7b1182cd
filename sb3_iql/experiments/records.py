"""What a cell record and a curves file must hold before a reader uses them.

A results folder is a plain folder: anyone can edit it. :func:`record_problem` checks a record of
``cells.jsonl`` against its key (the map, algorithm, variant, distance and seed the key names), its
label and its types (numbers finite, flags booleans); :func:`curves_problem` checks a curves file's
arrays (one dimension, finite numbers). Readers skip a record with a problem and say so in one
line (:class:`~sb3_iql.experiments.store.Store`), and refuse a bad curves file in one line.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_iql.experiments.names import VARIANT_NAMES, cell_label

#: what every cell record holds (and what readers check before using one)
REQUIRED = ("key", "map", "algo", "variant", "distance", "seed", "label", "optimal_length", "seconds")
#: the key's parts, in order: ``map/algo/variant/distance/seed``
KEY_PARTS = ("map", "algo", "variant", "distance", "seed")
TEXT = ("key", "map", "algo", "variant", "distance", "label")
#: numbers a record may hold (None: not measured); each must be finite
NUMBERS = (
    "optimal_length", "seconds", "eta", "d", "e", "n_episodes", "timesteps", "greedy_length", "ratio", "stopped_at",
    "steps_to_optimal", "seconds_to_optimal", "steps_to_optimum", "episodes_to_optimum", "paco_ant_steps",
    "paco_seconds", "warmup_seconds", "backups", "backups_to_optimum", "curve_stride",
)  # fmt: skip
FLAGS = ("converged", "greedy_success", "stopped")
#: what the key's parts may not be: the separators of keys and ids
_SEPARATORS = ("/", "@")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _hex(text: str) -> bool:
    return all(ch in "0123456789abcdef" for ch in text)


def record_problem(rec: Any) -> str | None:
    """None if ``rec`` is a usable cell record, else what is wrong with it, naming the field."""
    if not isinstance(rec, dict):
        return f"not a cell record (a JSON {type(rec).__name__}, expected an object)"
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        return f"not a cell record: no {', '.join(map(repr, missing))}"
    for k in TEXT:
        if not isinstance(rec[k], str):
            return f"field {k!r}: expected text, got {rec[k]!r:.40}"
    if not isinstance(rec["seed"], int) or isinstance(rec["seed"], bool) or rec["seed"] < 0:
        return f"field 'seed': expected a non-negative integer, got {rec['seed']!r:.40}"
    for k in NUMBERS:
        v = rec.get(k)
        if v is not None and not (_is_number(v) and math.isfinite(v)):
            return f"field {k!r}: expected a finite number, got {v!r:.40}"
    for k in FLAGS:
        if rec.get(k) is not None and not isinstance(rec[k], bool):
            return f"field {k!r}: expected true or false, got {rec[k]!r:.40}"
    parts = rec["key"].split("/")
    if len(parts) != len(KEY_PARTS):
        return f"field 'key': {rec['key']!r:.60} is not map/algo/variant/distance/seed"
    for name, part in zip(KEY_PARTS, parts, strict=True):
        if str(rec[name]) != part:
            return f"field {name!r}: {rec[name]!r:.40} contradicts the key {rec['key']!r}"
    if rec["algo"] == "iql" and rec["variant"] not in VARIANT_NAMES:
        return f"field 'variant': {rec['variant']!r:.40} is not an IQL variant ({', '.join(VARIANT_NAMES)})"
    if rec["label"] != cell_label(rec["algo"], rec["variant"], rec["distance"]):
        expected = cell_label(rec["algo"], rec["variant"], rec["distance"])
        return f"field 'label': {rec['label']!r:.40} is not the key's label {expected!r}"
    sid = rec.get("settings_id")
    if sid is not None and (not isinstance(sid, str) or any(s in sid for s in _SEPARATORS)):
        return f"field 'settings_id': expected an id, got {sid!r:.40}"
    if "id" in rec:
        rid = rec["id"]
        if not isinstance(rid, str) or rid.split("@")[0] != rec["key"] or (sid and rid != f"{rec['key']}@{sid}"):
            return f"field 'id': {rid!r:.60} is not the key@settings_id {rec['key']}@{sid}"
    settings = rec.get("settings")
    if settings is not None and not isinstance(settings, dict):
        return f"field 'settings': expected an object, got {settings!r:.40}"
    digest = (settings or {}).get("map_digest")
    if digest is not None and not (isinstance(digest, str) and len(digest) == 16 and _hex(digest)):
        return f"field 'settings.map_digest': expected 16 hex digits, got {digest!r:.40}"
    return None


def curves_problem(curves: dict[str, np.ndarray]) -> str | None:
    """None if every array of a curves file is one-dimensional and holds finite numbers."""
    for name, arr in curves.items():
        if arr.ndim != 1:
            return f"{name!r} has {arr.ndim} dimensions, expected 1 (one value per episode)"
        if arr.dtype.kind not in "biuf":
            return f"{name!r} holds {arr.dtype} values, expected numbers"
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            bad = int((~np.isfinite(arr)).sum())
            return f"{name!r} holds {bad} NaN or infinite values of {len(arr)}"
    return None
