"""A suite's rows in the append-only store: the learner's settings, the rows' ids, what a row must hold.

One row per (suite, mode, query). Its id is ``SUITE/MODE/QUERY@SETTINGS_ID``, the settings the hash of
everything that can change the row (:func:`row_settings`): the learner's settings, the map's digest, the
versions, and for a **fresh** row its own query (a fresh learner sees nothing else: the row is the same in
any selection that holds the query), for a **carried** row the whole ordered selection (its learner has
run every query before it). The rows go to ``queries.jsonl`` with the guarantees of
:class:`~sb3_iql.experiments.store.Store` (docs/store.md): appended whole or not at all, a torn line
skipped, every line checked when read (:func:`row_problem`).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from sb3_iql.engine.settings import CONVERGENCE_RULES
from sb3_iql.experiments.records import _cell, _hex, _is_number, _whole, settings_id
from sb3_iql.experiments.store import Store
from sb3_iql.experiments.suite.queries import Suite, SuiteQuery
from sb3_iql.iql.knowledge import map_digest
from sb3_iql.iql.variants import CLI_VARIANTS, PRESETS, learner_kwargs
from sb3_iql.utils.checks import MAX_SEED, MAX_TIMESTEPS

#: a carried learner (one model for the whole suite, moved to each query with ``set_env``) or a fresh one
#: (a new model per query)
MODES = ("carried", "fresh")
#: the store's file
SUITE_JSONL = "queries.jsonl"
#: the fields of a row that time it (they differ between two runs of the same row)
TIMING = ("seconds",)
#: the fields of a row that a second run of it must reproduce (a carried learner rebuilt by replay)
RESULTS = ("env_steps", "backups", "expansions", "episodes", "settled", "greedy_success", "greedy_length", "ok")
_TEXT = ("id", "key", "settings_id", "suite", "mode")
_COUNTS = ("position", "query", "env_steps", "backups", "expansions", "episodes", "line")
_LENGTHS = ("scen_optimal", "astar_length", "greedy_length")
_FLAGS = ("ok", "greedy_success", "settled")


@dataclass(frozen=True)
class Learner:
    """The learner of every query, as ``sb3-iql train`` takes it.

    :param algo: ``"iql"`` or ``"ql"`` (plain Q-learning: variant a).
    :param variant: :data:`~sb3_iql.iql.variants.CLI_VARIANTS`; ``"default"``: IQL's defaults (the octile bound,
        potential UCH, the exact planner on its own model), the learner whose map knowledge carries.
    :param distance: UCH's distance (None: the variant's).
    :param preset: ``"paper"`` or ``"paper-converging"`` (None: none).
    :param seed: the seed of every model.
    :param timesteps: each query's cap of env steps (None: ``learn()``'s own, from the map's free cells).
    :param stop_rule: ``"settled"`` or ``"paper"`` (None: the model's ``convergence_rule``).
    :param load: a saved model (``.zip``) that every fresh query, and a carried learner's first, starts from.
    """

    algo: str = "iql"
    variant: str = "default"
    distance: str | None = None
    preset: str | None = None
    seed: int = 0
    timesteps: int | None = None
    stop_rule: str | None = None
    load: str | None = None

    def __post_init__(self) -> None:
        choices = {"algo": ("iql", "ql"), "variant": CLI_VARIANTS, "stop_rule": (None, *CONVERGENCE_RULES)}
        choices["preset"] = (None, *PRESETS)
        for name, valid in choices.items():
            if getattr(self, name) not in valid:
                raise ValueError(f"{name} must be one of {', '.join(map(str, valid))}, got {getattr(self, name)!r}")
        if not (_whole(self.seed) and self.seed <= MAX_SEED):
            raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {self.seed!r}")
        if self.timesteps is not None and not (_whole(self.timesteps, 1) and self.timesteps <= MAX_TIMESTEPS):
            raise ValueError(f"timesteps must be a whole number in [1, {MAX_TIMESTEPS:.0e}], got {self.timesteps!r}")
        if self.load is not None and not Path(self.load).is_file():
            raise ValueError(f"{self.load}: no such model file (--load)")

    def kwargs(self) -> dict[str, Any]:
        """The ``IQL`` keyword arguments (``seed`` included)."""
        return learner_kwargs(self.algo, self.variant, self.distance, self.preset) | {"seed": self.seed}

    @cached_property
    def load_digest(self) -> str | None:
        """16 hex digits of the loaded model's bytes (None: no ``load``)."""
        if self.load is None:
            return None
        try:
            return hashlib.sha256(Path(self.load).read_bytes()).hexdigest()[:16]
        except OSError as exc:
            raise OSError(f"cannot read {self.load}: {exc.strerror or exc}") from None

    def settings(self) -> dict[str, Any]:
        """What of the learner can change a row (the loaded model by its content, not its path)."""
        return asdict(self) | {"load": self.load_digest}


def _versions() -> dict[str, str]:
    from sb3_iql.utils.version import __version__

    return {"sb3_iql": __version__}


def row_key(suite: Suite, mode: str, query: SuiteQuery) -> str:
    return f"{suite.name}/{mode}/{query.index}"


def row_settings(suite: Suite, learner: Learner, mode: str, query: SuiteQuery) -> dict[str, Any]:
    """Everything that can change the row of ``query`` (module docstring)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    out: dict[str, Any] = {"mode": mode, "learner": learner.settings(), "map_digest": map_digest(suite.grid, 8)}
    out["versions"] = _versions()
    if mode == "fresh":
        out["query"] = query.identity()
    else:
        out["selection"] = suite.selection_digest()
    return out


def row_ids(suite: Suite, learner: Learner, mode: str) -> list[tuple[str, dict[str, Any]]]:
    """``(id, settings)`` of each query's row, in run order."""
    out = []
    for q in suite.queries:
        settings = row_settings(suite, learner, mode, q)
        out.append((f"{row_key(suite, mode, q)}@{settings_id(settings)}", settings))
    return out


def _shape_problem(rec: dict[str, Any]) -> str | None:
    """The types and ranges of every field."""
    for k in _TEXT:
        if not isinstance(rec[k], str):
            return f"field {k!r}: expected text, got {rec[k]!r:.40}"
    for k in _COUNTS:
        if rec[k] is not None and not _whole(rec[k]):
            return f"field {k!r}: expected a whole number >= 0, got {rec[k]!r:.40}"
    if not _whole(rec["bucket"], -1):
        return f"field 'bucket': expected a whole number >= -1, got {rec['bucket']!r:.40}"
    for k in _LENGTHS:
        if rec[k] is not None and not _is_number(rec[k]):
            return f"field {k!r}: expected a finite number, got {rec[k]!r:.40}"
    if not (_is_number(rec["seconds"]) and rec["seconds"] >= 0):
        return f"field 'seconds': expected a number >= 0, got {rec['seconds']!r:.40}"
    for k in _FLAGS:
        if not isinstance(rec[k], bool):
            return f"field {k!r}: expected true or false, got {rec[k]!r:.40}"
    for k in ("start", "goal"):
        if not _cell(rec[k]):
            return f"field {k!r}: expected a [row, col] cell, got {rec[k]!r:.40}"
    if rec["error"] is not None and not isinstance(rec["error"], str):
        return f"field 'error': expected text or null, got {rec['error']!r:.40}"
    if not (isinstance(rec["notes"], list) and all(isinstance(n, str) for n in rec["notes"])):
        return f"field 'notes': expected a list of text, got {rec['notes']!r:.40}"
    return None


def row_problem(rec: Any) -> str | None:
    """None if ``rec`` is a usable suite row, else what is wrong with it, naming the field."""
    if not isinstance(rec, dict):
        return f"not a suite row (a JSON {type(rec).__name__}, expected an object)"
    missing = [k for k in ROW_FIELDS if k not in rec]
    if missing:
        return f"not a suite row: no {', '.join(map(repr, missing))}"
    problem = _shape_problem(rec)
    if problem:
        return problem
    if rec["mode"] not in MODES:
        return f"field 'mode': expected {' or '.join(MODES)}, got {rec['mode']!r:.40}"
    key = f"{rec['suite']}/{rec['mode']}/{rec['query']}"
    if rec["key"] != key:
        return f"field 'key': {rec['key']!r:.60} is not suite/mode/query {key!r}"
    sid = rec["settings_id"]
    if not _hex(sid, 12) or rec["id"] != f"{key}@{sid}":
        return f"field 'id': {rec['id']!r:.60} is not the key@settings_id {key}@{sid}"
    if not isinstance(rec["settings"], dict) or settings_id(rec["settings"]) != sid:
        return f"field 'settings': they are not the settings of the id {sid} (edited after the run?)"
    if rec["ok"] and (rec["error"] is not None or rec["greedy_length"] is None):
        return "field 'ok': true, but the row has an error or no greedy length"
    if not rec["ok"] and not rec["error"]:
        return "field 'error': missing, but ok is false"
    return None


#: every field of a row, in the order of ``queries.jsonl``
ROW_FIELDS = (
    "id", "key", "settings_id", "suite", "mode", "position", "query", "line", "bucket", "start", "goal",
    "scen_optimal", "astar_length", "greedy_length", "greedy_success", "settled", "ok", "error", "env_steps",
    "backups", "expansions", "episodes", "seconds", "notes", "settings",
)  # fmt: skip


class SuiteStore(Store):
    """The rows of ``sb3-iql suite`` in ``OUT/queries.jsonl`` (carried learners' checkpoints in ``OUT/models``)."""

    records_file = SUITE_JSONL
    folders = ("models",)
    written_by = "suite"

    def problem(self, rec: Any, reading: bool) -> str | None:
        return row_problem(rec)
