"""The documentation runs as written: every Python block of README.md and docs/*.md, and every
command of the README's command-line sections at smoke size (fewer seeds, steps and trials).

Blocks are discovered, so a block added to any of these files is run without a change here. A
block that cannot run in a test says so where a reader sees it: the line before it reads
``*Not run by the docs test: <reason>.*`` (a command inside a block: its comment says "not run by
the docs test"). Each block runs in a fresh folder, so every file it names must ship with the
package or be written by the block (``sb3_iql.cli.examples`` writes the README's example files).
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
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


def commands(block: Block) -> list[list[str]]:
    """The block's commands, continuation lines joined and comments dropped; not-run lines left out."""
    text = block.text.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        if not line.strip() or "not run by the docs test" in line:
            continue
        out.append(shlex.split(line, comments=True))
    return out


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


def run(argv: list[str]) -> None:
    """``sb3-iql ...`` in this process (its own entry point); anything else as a real process."""
    if argv[0] == "sb3-iql":
        from sb3_iql.cli.commands import main

        try:
            code = main(argv[1:])
        except SystemExit as exc:  # rl_zoo3 exits on its own
            code = int(exc.code or 0)
        assert code == 0, argv
        return
    exe = {"python": sys.executable}.get(argv[0]) or str(Path(sys.executable).with_name(argv[0]))
    done = subprocess.run([exe, *argv[1:]], capture_output=True, text=True)
    assert done.returncode == 0, (argv, done.stderr[-2000:])


@pytest.mark.slow
@pytest.mark.parametrize("block", COMMANDS, ids=[b.name for b in COMMANDS])
def test_readme_commands_run_at_smoke_size(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if block.skip:
        pytest.skip(block.skip)
    monkeypatch.chdir(tmp_path)
    for argv in commands(block):
        run(smoke(argv))


def test_smoke_keeps_the_command_and_shrinks_its_sizes() -> None:
    argv = shlex.split("sb3-iql compare --maps S10,S20 --seeds 20 --deep-steps 30000 --out results/")
    short = shlex.split("sb3-iql compare --maps S10 --seeds 1 --deep-steps 500 --out results/ --timesteps 3000")
    assert smoke(argv) == short
    argv.remove("--seeds"), argv.remove("20")
    assert smoke(argv)[-2:] == ["--seeds", "1"]  # added where the command leaves the default (20)
    block = Block(ROOT, 1, "bash", "a --x 1 \\\n  --y 2  # c\nb  # not run by the docs test: a server", "", None)
    assert commands(block) == [["a", "--x", "1", "--y", "2"]]
