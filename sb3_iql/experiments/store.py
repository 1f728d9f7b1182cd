"""The results store of ``sb3-iql compare``: an append-only ``cells.jsonl`` that cannot lose a record.

A results folder holds

* ``cells.jsonl``, the truth: one JSON record per finished cell, one line each;
* ``curves/<id>.npz``, each cell's episode curves, written before its line;
* ``maps/<digest>.txt``, every map a cell ran on (content-addressed, so ``plot`` can draw map files);
* derived files, rebuilt from the records: ``cells.csv`` here, ``summary.*`` (:mod:`sb3_iql.experiments.reports`).

Guarantees (``docs/store.md``):

* **Append-only.** A finished cell is one ``write`` of one line to ``cells.jsonl`` opened with
  ``O_APPEND``, then ``fsync``. No byte of the file is ever rewritten; a process killed in the
  middle of a write leaves a torn last line, which readers skip (that cell is redone) and the next
  writer closes with a newline before it appends.
* **Atomic derived files.** Everything else is written to a temporary file in the same folder,
  fsynced and ``os.replace``d, so a reader sees the old file or the new one, never half of one.
* **Several writers.** Appends and rebuilds of derived files hold a lock (``filelock``) on
  ``.cells.lock``; under it the writer first reads what others appended, and a cell already there
  is not appended again, so the union of all writers' cells survives, each cell once.
* **Reading never writes.** ``Store(out, readonly=True)`` opens nothing for writing and takes no lock.
* **Cells know their settings.** A record's ``id`` is ``key@settings_id``, the hash of every
  setting that can change its result (:func:`settings_id`); cells of other settings are other cells.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments.records import curves_problem, parse_int, record_problem
from sb3_iql.grid.maps import GridMap
from sb3_iql.utils.outputs import atomic_write, remove_stale_temps

JSONL, CSV, LOCK = "cells.jsonl", "cells.csv", ".cells.lock"
FIELDS = (
    "key", "settings_id", "map", "algo", "variant", "distance", "seed", "label", "converged", "eta", "d", "e",
    "n_episodes", "timesteps", "greedy_success", "greedy_length", "optimal_length", "ratio", "steps_to_optimal",
    "seconds_to_optimal", "seconds",
)  # fmt: skip
TIMING = ("seconds", "seconds_to_optimal")


# ---------------------------------------------------------------------------------------------- settings
def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        out |= _flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v}
    return out


def settings_difference(old: dict[str, Any], new: dict[str, Any]) -> str:
    """``"budget: 300 → 200000; deep_steps: (unset) → 5000"``: the settings that differ."""
    a, b = _flat(old), _flat(new)
    unset = "(unset)"
    diffs = [f"{k}: {a.get(k, unset)} → {b.get(k, unset)}" for k in sorted(a.keys() | b.keys()) if a.get(k) != b.get(k)]
    return "; ".join(diffs) or "no difference"


def map_digest(grid_map: GridMap) -> str:
    """16 hex digits identifying a map's obstacles, start and goal (its name does not count)."""
    h = hashlib.sha256(repr((grid_map.shape, grid_map.start, grid_map.goal)).encode())
    h.update(np.ascontiguousarray(grid_map.grid).tobytes())
    return h.hexdigest()[:16]


def record_id(rec: dict[str, Any]) -> str:
    """A record's identity: ``key@settings_id`` (records from before settings ids: the key)."""
    return str(rec.get("id") or rec["key"])


# ---------------------------------------------------------------------------------------------- store
class Store:
    """The records of a results folder, by id; the only writer of ``cells.jsonl`` and ``cells.csv``.

    :param out: the results folder (created unless ``readonly``).
    :param readonly: only read: the folder must hold ``cells.jsonl``; nothing is created or locked.
    :param lock_timeout: seconds to wait for another writer's lock before giving up (one-line ``OSError``).

    A whole line that is not a usable cell record (:func:`~sb3_iql.experiments.records.record_problem`: valid
    JSON whose fields contradict its key, have the wrong type, are NaN, ...) is skipped and counted
    in :attr:`skipped`; :meth:`note` says so in one line.

    A subclass keeps other records with the same guarantees: it names its file (:attr:`records_file`),
    its folders (:attr:`folders`), the command that writes them (:attr:`written_by`) and checks its
    records (:meth:`problem`); ``sb3-iql suite``'s :class:`~sb3_iql.experiments.suite.records.SuiteStore`.
    """

    #: the append-only file of the records, in ``out``
    records_file = JSONL
    #: the folders beside it (created by a writer, stale temporary files removed)
    folders: tuple[str, ...] = ("curves", "maps")
    #: the command that writes the records (named when a read-only store finds none)
    written_by = "compare"

    def __init__(self, out: str | Path, readonly: bool = False, lock_timeout: float = 120.0) -> None:
        self.out = Path(out)
        self.jsonl = self.out / self.records_file
        self.readonly = readonly
        self.records: dict[str, dict[str, Any]] = {}
        self.torn = 0  #: lines cut by a killed writer (skipped; their cells are redone)
        self.skipped: list[str] = []  #: ``"line N: problem"`` of every whole line that is not a usable record
        self._shapes: dict[Any, tuple[int, int] | None] = {}  # map digest (or name) → its shape
        self._offset = 0  # bytes of cells.jsonl parsed (whole lines)
        self._lines = 0
        if readonly:
            if not self.out.is_dir():
                raise ValueError(f"{self.out}: no such results folder")
            if not self.jsonl.is_file():
                raise ValueError(
                    f"no {self.records_file} in {self.out}: run `sb3-iql {self.written_by} --out {self.out}` first"
                )
        else:
            from filelock import FileLock

            try:
                for folder in (self.out, *(self.out / f for f in self.folders)):
                    folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OSError(f"cannot create the results folder {self.out}: {exc.strerror or exc}") from None
            self._lock = FileLock(str(self.out / LOCK), timeout=lock_timeout)
            self._lock_timeout = lock_timeout
            for folder in (self.out, *(self.out / f for f in self.folders)):
                remove_stale_temps(folder)
        self.refresh()

    # ------------------------------------------------------------------ reading
    def refresh(self) -> int:
        """Parse the lines appended since the last call (by any process); the number of new records."""
        try:
            with open(self.jsonl, "rb") as fh:
                fh.seek(self._offset)
                data = fh.read()
        except FileNotFoundError:
            return 0
        except OSError as exc:
            raise OSError(f"cannot read {self.jsonl}: {exc.strerror or exc}") from None
        before = len(self.records)
        end = data.rfind(b"\n") + 1
        for raw in data[:end].split(b"\n")[:-1]:
            self._lines += 1
            self._take(raw, self._lines, whole=True)
        self._offset += end
        if data[end:].strip():  # no newline yet: a record if complete, else a write in progress or torn
            self._take(data[end:], self._lines + 1, whole=False)
        return len(self.records) - before

    def _take(self, raw: bytes, lineno: int, whole: bool) -> None:
        if not raw.strip():
            return
        try:
            rec = json.loads(raw, parse_int=parse_int)  # an integer too long for Python: a placeholder
        except RecursionError:  # valid-looking JSON nested too deep to read: not a record
            rec = None
            problem: str | None = "nested too deeply to be a cell record"
        except ValueError:  # cut by a kill (or still being written): that cell is redone
            self.torn += whole
            return
        else:
            problem = self.problem(rec, reading=True)
        if problem:  # a complete line only: a line without its newline may still be being written
            if whole:
                self.skipped.append(f"line {lineno}: {problem}")
            return
        self.records.setdefault(record_id(rec), rec)  # the first copy wins; duplicates count once

    def problem(self, rec: Any, reading: bool) -> str | None:
        """None if ``rec`` is a usable record, else what is wrong with it (``reading``: a line of the file, whose
        greedy path is checked against its map too)."""
        return record_problem(rec, self._shape(rec) if reading else None)

    def _shape(self, rec: Any) -> tuple[int, int] | None:
        """``(rows, cols)`` of a record's map (its ``maps/<digest>.txt``, else the built-in map of its name),
        once per map; None if unknown (:meth:`map_of` says why when the map is needed)."""
        from sb3_iql.grid.maps import builtin_map_names, load_builtin_map

        settings = rec.get("settings") if isinstance(rec, dict) else None
        digest = settings.get("map_digest") if isinstance(settings, dict) else None
        name = rec.get("map") if isinstance(rec, dict) else None
        base = name.split(":")[0] if isinstance(name, str) else None
        where = digest if isinstance(digest, str) else base
        if where not in self._shapes:
            shape = None
            path = self.out / "maps" / f"{digest}.txt"
            try:
                if isinstance(digest, str) and path.is_file():
                    shape = GridMap.from_file(path).shape
                elif base in builtin_map_names():
                    shape = load_builtin_map(str(base)).shape
            except (ValueError, OSError):
                shape = None
            self._shapes[where] = shape
        return self._shapes[where]

    def note(self) -> str | None:
        """One line naming the file, the first skipped line and its field, and how many were skipped."""
        if not self.skipped:
            return None
        more = f" (and {len(self.skipped) - 1} more line(s))" if len(self.skipped) > 1 else ""
        return f"{self.jsonl}: skipped {len(self.skipped)} record(s) that are not usable: {self.skipped[0]}{more}"

    def curves_path(self, rid: str) -> Path:
        return self.out / "curves" / (rid.replace("/", "_") + ".npz")

    def curves(self, rec: dict[str, Any]) -> dict[str, np.ndarray]:
        """A record's episode curves (``{}`` if it has none).

        :raises ValueError: a curves file that is not a readable ``.npz`` (naming the file).
        """
        path = self.curves_path(record_id(rec))
        if not path.exists():
            return {}
        try:
            with np.load(path, allow_pickle=False) as npz:
                out = {k: npz[k] for k in npz.files}
        except Exception as exc:  # zipfile, pickle and format errors all mean the same: unreadable
            raise ValueError(f"{path}: not a readable curves file ({type(exc).__name__}: {exc})") from None
        problem = curves_problem(out)
        if problem:
            raise ValueError(f"{path}: not a usable curves file: {problem}")
        return out

    def map_of(self, rec: dict[str, Any]) -> GridMap:
        """The map a record ran on: ``maps/<digest>.txt``, else the built-in map of its name.

        :raises ValueError: one line naming the map file, if its content is not the map of its digest
            (edited after the run), or no map is found.
        """
        from sb3_iql.grid.maps import builtin_map_names, load_builtin_map

        digest = (rec.get("settings") or {}).get("map_digest")
        path = self.out / "maps" / f"{digest}.txt"
        if digest and path.is_file():
            gm = GridMap.from_file(path, name=rec["map"])
            if map_digest(gm) != digest:
                found = map_digest(gm)
                raise ValueError(f"{path}: the map is not the one of its digest (edited after the run?): {found}")
            return gm
        if rec["map"] in builtin_map_names():
            return load_builtin_map(rec["map"])
        raise ValueError(f"{self.out}: no map for cell {rec['key']!r} ({path} is missing)")

    # ------------------------------------------------------------------ writing
    @contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the folder's write lock (reentrant), after reading what other writers appended."""
        from filelock import Timeout

        if self.readonly:
            raise ValueError(f"{self.out}: the store was opened read-only")
        lock_path = self.out / LOCK
        try:
            self._lock.acquire()
        except Timeout:
            raise OSError(
                f"{lock_path}: another sb3-iql process has held the lock for {self._lock_timeout:g} s"
            ) from None
        except OSError as exc:
            raise OSError(f"cannot lock {lock_path}: {exc.strerror or exc}") from None
        try:
            self.refresh()
            yield
        finally:
            self._lock.release()

    def add(self, rec: dict[str, Any]) -> bool:
        """Append a finished cell (its ``_curves`` go to ``curves/`` first); False if it is already stored.

        :raises ValueError: a record readers would skip (:func:`~sb3_iql.experiments.records.record_problem`).
        """
        curves = rec.pop("_curves", {})
        problem = self.problem(rec, reading=False)
        if problem:
            raise ValueError(f"not stored in {self.jsonl}: {problem}")
        rid = record_id(rec)
        line = (json.dumps(rec) + "\n").encode()
        with self.locked():
            if rid in self.records:  # another process finished it meanwhile: keep theirs
                return False
            if curves:
                buf = io.BytesIO()
                np.savez_compressed(buf, **{str(k): np.asarray(v) for k, v in curves.items()})  # type: ignore[arg-type]
                atomic_write(self.curves_path(rid), buf.getvalue())
            self._append(line)
            self.refresh()
        return True

    def _append(self, line: bytes) -> None:
        jl = self.jsonl
        created = not jl.exists()
        try:
            fd = os.open(jl, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OSError(f"cannot open {jl} to append: {exc.strerror or exc}") from None
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                line = b"\n" + line  # a torn last line stays a line of its own, which readers skip
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        except OSError as exc:
            raise OSError(
                f"cannot append to {jl}: {exc.strerror or exc}; the records before are intact, rerun to redo this cell"
            ) from None
        finally:
            os.close(fd)
        if created:  # the new directory entry survives a power cut too
            dfd = os.open(self.out, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)

    def save_map(self, grid_map: GridMap) -> Path:
        """``maps/<digest>.txt`` of ``grid_map`` (written once; same content, same name)."""
        path = self.out / "maps" / f"{map_digest(grid_map)}.txt"
        if not path.exists():
            atomic_write(path, grid_map.to_text())
        return path

    def write_csv(self) -> Path:
        """Rebuild ``cells.csv`` from every record (under the lock, so the newest rebuild wins)."""
        with self.locked():
            buf = io.StringIO()
            writer = csv.DictWriter(buf, FIELDS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(self.records.values())
            atomic_write(self.out / CSV, buf.getvalue())
        return self.out / CSV
