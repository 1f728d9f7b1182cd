"""The documentation runs as written: every Python block of README.md and docs/*.md, and every
command of the README's command-line sections, in a fresh clone of the repository.

Blocks are discovered, so a block added to any of these files is run without a change here. A
block that cannot run in a test says so where a reader sees it: the line before it reads
``*Not run by the docs test: <reason>.*`` (a command inside a block: its comment says "not run by
the docs test"). Each block runs in a fresh folder, so every file it names must ship with the
package or be written by the block (``sb3_iql.cli.examples`` writes the README's example files).

A command runs as written unless its comment states a duration of a minute or more ("(about 10 min)"):
those run at smoke size (fewer seeds, steps and trials), and a command that states none must finish
within :data:`AS_WRITTEN_SECONDS`. The commands run in a copy of the repository's tracked files with
no numba cache, as a fresh clone has it: its first command must say, in one line, that it compiles.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NOT_RUN = "*Not run by the docs test:"
#: the README sections whose shell blocks are commands to run
COMMAND_SECTIONS = ("Command line", "rl-zoo configs and tuning")


@dataclass
class Block:
    path: Path
    line: int  # of the opening fence, 1-based
    lang: str
    text: str
    section: str  # the nearest ``##`` heading above
    skip: str | None  # the reason it is not run, if marked so

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a markdown file."""
    out: list[Block] = []
    lines = path.read_text().splitlines()
    section, i = "", 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("## "):
            section = line[3:].strip()
        fence = re.match(r"^(```+)\s*([\w-]*)", line)
        if fence:
            end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith(fence.group(1)))
            before = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
            skip = before.strip()[len(NOT_RUN) :].strip(" *.") if before.strip().startswith(NOT_RUN) else None
            out.append(Block(path, i + 1, fence.group(2).lower(), "\n".join(lines[i + 1 : end]), section, skip))
            i = end
        i += 1
    return out


ALL = [b for path in DOCS for b in blocks(path)]
PYTHON = [b for b in ALL if b.lang == "python"]
COMMANDS = [b for b in ALL if b.path.name == "README.md" and b.lang in ("bash", "sh") and b.section in COMMAND_SECTIONS]


def test_the_docs_have_blocks_and_every_skip_gives_a_reason() -> None:
    assert len(PYTHON) >= 8 and len(COMMANDS) >= 2  # the discovery found the README's and docs' blocks
    for b in ALL:
        assert b.skip is None or len(b.skip) > 10, f"{b.name}: say why it is not run"


@pytest.mark.parametrize("block", PYTHON, ids=[b.name for b in PYTHON])
def test_python_block_runs_as_written(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if block.skip:
        pytest.skip(block.skip)
    monkeypatch.chdir(tmp_path)  # the files a block names are the package's or its own
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a block's warnings are for its reader, not this test
        exec(compile(block.text, block.name, "exec"), {"__name__": "__docs__"})


# ---------------------------------------------------------------------------------------------- commands
#: option → its smoke value (a run of seconds that still runs every part of the command)
SMOKE = {"--seeds": "1", "--deep-seeds": "1", "--deep-steps": "500", "--timesteps": "3000", "--n-trials": "1"}
SMOKE |= {"-n": "1000", "--jobs": "1", "--greedy-every": "250"}
#: options a smoke run adds when the command does not give them
ADDED = {"train": {"--timesteps": "3000"}, "compare": {"--timesteps": "3000", "--seeds": "1"}}
ADDED |= {"reproduce": {"--maps": "S10"}}
ADDED |= {"zoo train": {"-n": "1000"}, "zoo enjoy": {"-n": "100"}}


#: a duration stated in a command's comment: "(about 10 min)", "(56 s)", "(~2 min)"
DURATION = re.compile(r"\((?:about |~|≈ ?)?(\d+(?:\.\d+)?) ?(s|min|h)\b")
#: a command that states no duration must finish within this many seconds when run as written
AS_WRITTEN_SECONDS = 90.0


@dataclass
class Command:
    argv: list[str]
    comment: str  # the text after " # ", if any

    @property
    def stated_seconds(self) -> float | None:
        found = DURATION.search(self.comment)
        if found is None:
            return None
        return float(found.group(1)) * {"s": 1, "min": 60, "h": 3600}[found.group(2)]

    @property
    def as_written(self) -> bool:
        """Run as written (it takes under a minute), else at smoke size."""
        stated = self.stated_seconds
        return stated is None or stated < 60


def parsed(block: Block) -> list[Command]:
    """The block's commands with their comments, continuation lines joined; not-run lines left out."""
    text = block.text.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith("#") or "not run by the docs test" in line:
            continue
        code, _, comment = re.split(r"(\s#\s)", line, maxsplit=1) if re.search(r"\s#\s", line) else (line, "", "")
        out.append(Command(shlex.split(code), comment.strip()))
    return out


def commands(block: Block) -> list[list[str]]:
    """The block's commands, continuation lines joined and comments dropped; not-run lines left out."""
    return [c.argv for c in parsed(block)]


def smoke(argv: list[str]) -> list[str]:
    """``argv`` at smoke size: :data:`SMOKE` values, the first of several ``--maps``, :data:`ADDED` options."""
    out = list(argv)
    for i, a in enumerate(out[:-1]):
        if a in SMOKE:
            out[i + 1] = SMOKE[a]
        elif a == "--maps":
            out[i + 1] = out[i + 1].split(",")[0]
    sub = " ".join(out[1:3]) if out[1:2] == ["zoo"] else out[1] if len(out) > 1 else ""
    for opt, value in ADDED.get(sub, {}).items():
        if opt not in out:
            out += [opt, value]
    return out


# ---------------------------------------------------------------------------------------------- a fresh clone
#: the line a command prints before numba's first compile (sb3_iql.utils.numba_cache.compile_note)
COMPILING = "compiling the engine's numba kernels"


def tracked_files() -> list[str]:
    """What a clone of the repository holds: its tracked files, and new files git does not ignore."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True
    )
    if listed.returncode != 0:
        pytest.skip("not a git checkout: no clone to make")
    return sorted({f for f in listed.stdout.splitlines() if (ROOT / f).is_file()})


@dataclass
class Clone:
    root: Path

    def run(self, argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
        """``sb3-iql ...``, ``python ...`` or another of the venv's programs, from this clone's package."""
        exe = {"sb3-iql": [sys.executable, "-m", "sb3_iql.cli.commands"], "python": [sys.executable]}.get(argv[0])
        exe = exe or [str(Path(sys.executable).with_name(argv[0]))]
        env = {**os.environ, "PYTHONPATH": str(self.root), "MPLBACKEND": "Agg"}
        env.pop("NUMBA_CACHE_DIR", None)
        return subprocess.run([*exe, *argv[1:]], cwd=cwd, env=env, capture_output=True, text=True)


@pytest.fixture(scope="module")
def clone(tmp_path_factory: pytest.TempPathFactory) -> Clone:
    """A copy of the repository as a fresh clone has it (no numba cache, no results), its kernels compiled by
    its first command, which must say so in one line first; the same command again says nothing of it."""
    root = tmp_path_factory.mktemp("clone")
    for name in tracked_files():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes((ROOT / name).read_bytes())
    assert not list(root.rglob("*.nbi"))
    made = Clone(root)
    first = ["sb3-iql", "train", "S10", "--variant", "d", "--timesteps", "5000", "--no-progress"]
    cold = made.run(first, root)
    assert cold.returncode == 0, cold.stderr[-2000:]
    notes = [line for line in cold.stderr.splitlines() if COMPILING in line]
    assert len(notes) == 1 and "first run only" in notes[0], cold.stderr[-2000:]
    warm = made.run(first, root)
    assert warm.returncode == 0 and COMPILING not in warm.stderr, warm.stderr[-2000:]
    return made


@pytest.mark.slow
@pytest.mark.parametrize("block", COMMANDS, ids=[b.name for b in COMMANDS])
def test_readme_commands_run_as_written_in_a_fresh_clone(block: Block, clone: Clone, tmp_path: Path) -> None:
    if block.skip:
        pytest.skip(block.skip)
    for command in parsed(block):
        argv = command.argv if command.as_written else smoke(command.argv)
        t0 = time.perf_counter()
        done = clone.run(argv, tmp_path)
        seconds = time.perf_counter() - t0
        assert done.returncode == 0, (argv, done.stderr[-2000:])
        if command.as_written:  # at smoke size a deep learner need not reach the goal
            assert "goal not reached" not in done.stdout, (argv, done.stdout[-2000:])
        if command.as_written and command.stated_seconds is None:
            assert seconds < AS_WRITTEN_SECONDS, f"{' '.join(argv)}: {seconds:.0f} s; say how long it takes"


@pytest.mark.slow
def test_python_blocks_run_in_a_fresh_clone(clone: Clone, tmp_path: Path) -> None:
    """Every Python block of README.md and docs/*.md, each in a fresh folder, from the clone's package."""
    runner = tmp_path / "run_blocks.py"
    runner.write_text(RUNNER)
    listed = [(str(b.path.relative_to(ROOT)), b.line) for b in PYTHON if not b.skip]
    done = clone.run(["python", str(runner), str(clone.root), repr(listed)], tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert done.stdout.count("ok ") == len(listed), done.stdout[-3000:]


#: runs the listed blocks of the clone's docs, each in a fresh folder (argv: the clone, the blocks)
RUNNER = """
import ast, os, sys, tempfile, traceback, warnings
sys.path.insert(0, os.path.join(sys.argv[1], "tests"))
from test_docs import blocks
from pathlib import Path
root, failed = Path(sys.argv[1]), 0
for name, line in ast.literal_eval(sys.argv[2]):
    block = next(b for b in blocks(root / name) if b.line == line)
    os.chdir(tempfile.mkdtemp())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            exec(compile(block.text, f"{name}:{line}", "exec"), {"__name__": "__docs__"})
        print("ok", name, line, flush=True)
    except Exception:
        failed += 1
        print("FAILED", name, line, traceback.format_exc(), flush=True)
sys.exit(1 if failed else 0)
"""


def test_smoke_keeps_the_command_and_shrinks_its_sizes() -> None:
    argv = shlex.split("sb3-iql compare --maps S10,S20 --seeds 20 --deep-steps 30000 --out results/")
    short = shlex.split("sb3-iql compare --maps S10 --seeds 1 --deep-steps 500 --out results/ --timesteps 3000")
    assert smoke(argv) == short
    argv.remove("--seeds"), argv.remove("20")
    assert smoke(argv)[-2:] == ["--seeds", "1"]  # added where the command leaves the default (20)
    block = Block(ROOT, 1, "bash", "a --x 1 \\\n  --y 2  # c\nb  # not run by the docs test: a server", "", None)
    assert commands(block) == [["a", "--x", "1", "--y", "2"]]
