"""What the README, the CLI's help and docs/paper.md say the learners are, checked against what they are
(issues 27 and 29): the default is this project's learner, not the paper's; the paper's IQL is one argument
away; what the paper does not have is said where a user first looks; a newcomer's first steps are written
down. Where a claim is a measurement, the test measures it again on held-out seeds or maps of its own.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sb3_iql import IQL
from sb3_iql.grid.mapgen import maze
from sb3_iql.grid.maps import GridMap
from sb3_iql.iql.many_seeds import run_batch
from sb3_iql.iql.variants import variant_kwargs

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = {p.name: p.read_text(encoding="utf-8") for p in (ROOT / "docs").glob("*.md")}


def _flat(text: str) -> str:
    return " ".join(text.split())


def _section(text: str, heading: str) -> str:
    """The text under a ``## heading`` up to the next ``## ``."""
    start = text.index(f"\n## {heading}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def _opening() -> str:
    """The README above its first ``## `` heading: what the project is."""
    return README[: README.index("\n## ")]


# ---------------------------------------------------------------------------------------------- the default
def test_the_opening_says_the_default_is_not_the_papers_and_where_the_papers_iql_is() -> None:
    opening = _flat(_opening())
    assert "not the paper's algorithm" in opening
    assert "IQL(env, planning_steps=0)" in opening and 'preset="paper"' in opening
    assert "octile bound" in opening and "potential UCH" in opening
    assert "Improved Q-learning" in opening and "Implicit Q-Learning" in opening  # the naming note


def test_the_number_of_settings_the_default_changes_is_the_codes() -> None:
    """The opening and docs/paper.md give the number of settings in which IQL(env) differs from the preset."""
    default, paper = IQL("GridS20-v0").get_settings(), IQL("GridS20-v0", preset="paper").get_settings()
    differ = [k for k in default if default[k] != paper[k]]
    words = {10: "ten", 11: "eleven", 12: "twelve"}
    said = f"{words.get(len(differ), len(differ))} settings"
    assert said in _flat(_opening()), said
    assert f"in {len(differ)} of the {len(default)} settings" in _flat(DOCS["paper.md"])
    assert all(f"`{k}`" in DOCS["paper.md"] for k in differ)


def test_the_readme_puts_what_it_is_install_quickstart_and_usage_first() -> None:
    lines = README.splitlines()
    heads = [i for i, line in enumerate(lines) if line.startswith("## ")]
    names = [lines[i][3:].strip() for i in heads]
    assert names[:4] == ["Install", "Quickstart", "Usage", "Results"]
    assert heads[names.index("Usage")] < 80  # the front door fits the first screenfuls
    usage = _section(README, "Usage")
    assert "```python" in usage and "model.learn()" in usage
    quick = _section(README, "Quickstart")
    assert "make demo" in quick and "make test" in quick and "GridS20-v0" in quick
    results = _section(README, "Results")
    for page in ("results.md", "scaling.md", "real_maps.md", "planning.md", "variants.md", "paper.md"):
        assert f"docs/{page}" in results, page
    assert "|---" not in README[: README.index("\n### The paper's variants")]  # the tables live on the pages


def _usage_lines() -> list[tuple[str, str]]:
    """``(call, comment)`` of every ``IQL("GridS20-v0", ...)  # comment`` line of the README's blocks."""
    return re.findall(r'^(IQL\("GridS20-v0"[^\n#]*\))\s+#\s*([^\n]+)$', README, re.M)


@pytest.mark.parametrize(
    ("letter", "words"), [("a", "plain Q-learning"), ("b", "PACO"), ("c", "UCH"), ("d", "the paper's IQL")]
)
def test_each_variant_line_of_the_readme_builds_that_variant_model_free(letter: str, words: str) -> None:
    lines = [(call, note) for call, note in _usage_lines() if note.startswith(f"{letter})")]
    assert len(lines) == 1, lines
    call, note = lines[0]
    assert words in note
    model = eval(call, {"IQL": IQL})  # the line as written
    assert model.variant == letter and model.effective_planning_steps == 0


def test_the_readmes_default_line_is_not_called_variant_d() -> None:
    default = [note for call, note in _usage_lines() if call == 'IQL("GridS20-v0")']
    assert len(default) == 1 and not default[0].startswith("d)") and "in the paper" in default[0]
    model = IQL("GridS20-v0")
    assert model.effective_planning_steps == "all" and model.variant == "custom"  # the bound is not PACO


def test_the_cli_help_says_what_the_default_is() -> None:
    def helps(*argv: str) -> str:
        done = subprocess.run(
            [sys.executable, "-m", "sb3_iql.cli.commands", *argv, "--help"], capture_output=True, text=True
        )
        assert done.returncode == 0
        return _flat(done.stdout)

    top, train = helps(), helps("train")
    assert "not the paper's" in top and "--variant d" in top and "PACO warm start + UCH shaping, tabular" not in top
    assert "default: IQL's defaults" in train and "d: the paper's IQL" in train and "not in the paper" in train
    from sb3_iql.cli.zoo import ALGOS_NOTE

    assert "planning_steps: 0" in ALGOS_NOTE  # the zoo's iql names its planning, and the paper's model-free IQL


def test_paper_md_marks_the_bound_and_potential_uch_as_not_in_the_paper() -> None:
    text = DOCS["paper.md"]
    rows = [line for line in text.splitlines() if line.startswith("| not in the paper |")]
    assert any("octile bound" in r for r in rows) and any("potential UCH" in r for r in rows)
    step7 = next(line for line in text.splitlines() if line.startswith("| init. Step 7 |"))
    assert "not a reading of Steps 6–7" in step7 and "reads Steps 6–7 as" not in step7
    assert "closest reading" not in _flat(text) and "closest reading" not in _flat(README)
    assert "nothing later mentions exploration" not in _flat(text)


def test_under_its_own_settings_the_papers_iql_is_slower_than_plain_q_learning() -> None:
    """Held-out seeds (40-44) of the claim the README and paper.md make from the reproduction's 0-19."""
    seeds = list(range(40, 45))
    ql = run_batch("GridS10-v0", seeds, 2_000_000, n_jobs=1, preset="paper", **variant_kwargs("a"))
    iql = run_batch("GridS10-v0", seeds, 2_000_000, n_jobs=1, preset="paper", **variant_kwargs("d"))
    assert all(lr.convergence.converged for lr in (*ql.learners, *iql.learners))
    d_ql = np.mean([lr.convergence.d for lr in ql.learners])
    d_iql = np.mean([lr.convergence.d for lr in iql.learners])
    assert d_iql > 1.5 * d_ql  # more episodes to the paper's own d
    assert iql.timesteps > 3 * ql.timesteps  # and several times the env steps
    assert "slower than plain Q-learning" in _flat(_opening())


# ---------------------------------------------------------------------------------------------- the parts
class MinusEuclid:
    """An unshaped learner's initial table Q0(s, a) = −Euclid(s, goal): a heuristic initialisation."""

    @staticmethod
    def make() -> object:
        from sb3_iql.iql.warm_start import QTableWarmStart, WarmTable

        class Start(QTableWarmStart):
            def build(self, grid, q_table, seed):  # type: ignore[no-untyped-def]
                gm = grid.grid_map
                rows, cols = np.divmod(np.arange(gm.n_states), gm.n_cols)
                d = np.hypot(rows - gm.goal[0], cols - gm.goal[1])
                return WarmTable(np.repeat(-d[:, None], q_table.shape[1], axis=1))

        return Start()


@pytest.mark.parametrize("seed", [5, 6])
def test_variant_c_is_q_learning_started_from_minus_the_euclidean_distance(seed: int) -> None:
    """Potential UCH with Q0 = 0 (variant c) and no shaping with Q0 = −Euclid(s) make the same choices
    (Wiewiora 2003) up to rounding, which flips a random tie-break now and then: on held-out random maps the
    median env steps to the optimum agree within 3 %, both far below plain Q-learning's."""
    gm = GridMap.random(18, 0.25, seed=900 + seed)
    seeds = list(range(10))
    c = run_batch(gm, seeds, 400_000, n_jobs=1, track_greedy=True, **variant_kwargs("c"))
    e = run_batch(
        gm,
        seeds,
        400_000,
        n_jobs=1,
        track_greedy=True,
        warm_start=MinusEuclid.make(),
        reward_shaping=None,
        planning_steps=0,
    )
    a = run_batch(gm, seeds, 400_000, n_jobs=1, track_greedy=True, **variant_kwargs("a"))

    def median(result: object) -> float:
        steps = [lr.to_optimum[1] for lr in result.learners]  # type: ignore[attr-defined]
        return float(np.median(steps))

    assert all(lr.to_optimum is not None for r in (c, e, a) for lr in r.learners)
    assert abs(median(c) - median(e)) <= 0.03 * median(e)
    assert median(c) < 0.5 * median(a)
    for name in ("README.md", "results.md", "variants.md"):
        text = _flat(README if name == "README.md" else DOCS[name])
        assert "makes the table optimistic" not in text and "what helps without one" not in text, name


def test_the_colony_bound_is_a_dijkstra_over_the_true_moves_of_the_cells_the_ants_stood_on() -> None:
    """Where the ants stood on every free cell (S10) the colony bound is the exact cost-to-go of every
    reachable cell (A* from each, an independent measure); on held-out mazes, where they did not, it stays
    at or below the true cost-to-go and is exact on a cell whose moves the ants never needed to guess."""
    import gymnasium as gym

    from sb3_iql import shortest_path
    from sb3_iql.envs import GridEnv
    from sb3_iql.grid.bounds import free_space_distance
    from sb3_iql.iql.warm_start import colony_cells
    from sb3_iql.paco.search import run_paco

    def true_cost(gm: GridMap) -> np.ndarray:
        out = np.full(gm.n_states, np.inf)
        for s in np.flatnonzero(gm.grid.ravel() == 0):
            out[s] = shortest_path(gm, start=divmod(int(s), gm.n_cols))[0]
        return out

    for gm, all_seen in ((gym.make("GridS10-v0").unwrapped.grid_map, True), (maze(11, seed=1_111), False)):
        tables = GridEnv(gm).tables
        truth = true_cost(gm)
        reach = np.isfinite(truth)
        seen = colony_cells(run_paco(gm, seed=0).pheromone, tables)
        bound = free_space_distance(gm, tables, seen)
        assert (bound[reach] <= truth[reach] + 1e-9).all()
        if all_seen:
            assert seen[reach].all()
            np.testing.assert_allclose(bound[reach], truth[reach], atol=1e-9)
        else:
            assert not seen[reach].all() and np.isclose(bound[reach], truth[reach]).any()
    assert "Dijkstra over the true moves" in _flat(README) and "Dijkstra over the true moves" in _flat(
        DOCS["variants.md"]
    )


def test_every_map_where_the_colony_loses_in_total_work_is_named() -> None:
    """docs/variants.md's colony paragraph names every map of its re-measured table where the colony bound's
    env steps plus PACO's ant steps exceed the bound alone's env steps."""
    text = DOCS["variants.md"]
    table = text[text.index("<!-- colony table -->") : text.index("<!-- end colony table -->")]
    losing = []
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) > 3 and re.fullmatch(r"\d+\.\d+", cells[-1]) and float(cells[-1]) > 1.0:
            losing.append(cells[0])
    assert losing, "the table lists no map where the colony loses: check the markers"
    paragraph = _flat(text[text.index("<!-- end colony table -->") :].split("\n\n")[1])
    for name in losing:
        assert name in paragraph, name


def test_the_octile_polish_reads_cells_no_ant_stood_on() -> None:
    """The polish is a local search on the true map: one ant's walk on held-out open maps, polished, passes
    cells the ant never stood on, and is never longer than without the polish."""
    from sb3_iql.envs import GridEnv
    from sb3_iql.iql.warm_start import colony_cells
    from sb3_iql.paco.search import run_paco

    for s in range(3):
        gm = GridMap.random(30, 0.1, seed=3_000 + s)
        tables = GridEnv(gm).tables
        one_ant = {"n_ants": 1, "n_iterations": 1, "relink": False, "seed": s}
        polished, plain = run_paco(gm, polish="octile", **one_ant), run_paco(gm, polish="none", **one_ant)
        assert polished.best_length <= plain.best_length + 1e-9
        seen = colony_cells(polished.pheromone, tables)  # the cells of the ant's walk
        cells = np.asarray(polished.best_path)
        assert (~seen[cells[:, 0] * gm.n_cols + cells[:, 1]]).sum() > 0
    paco = _flat(DOCS["paco.md"])
    assert "no search, no planner" not in paco and "local search on the true map" in paco


# ---------------------------------------------------------------------------------------------- a newcomer
def test_the_install_section_installs_from_a_checkout_and_says_how_to_use_the_venv() -> None:
    install = _section(README, "Install")
    assert install.index("make install") < install.index('pip install "sb3-iql')  # the checkout first
    assert "not on a public index yet" in install and "Once published" in install
    assert "source .venv/bin/activate" in install and ".venv/bin/sb3-iql" in install
    assert README.index("source .venv/bin/activate") < README.index("## Usage")


def test_the_readme_quotes_the_compile_line_the_code_prints(tmp_path: Path) -> None:
    """The line the README and docs/install.md show is the one a cold cache makes a command print."""
    import shutil

    from sb3_iql.utils import numba_cache

    for name in numba_cache.KERNEL_MODULES:  # a package with no cache, as a fresh clone has it
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(numba_cache.PACKAGE / name, tmp_path / name)
    note = numba_cache.compile_note(tmp_path)
    assert note is not None
    shown = note.split(" (")[0]  # "compiling the engine's numba kernels"
    assert shown in _flat(_section(README, "Install")) and shown in _flat(DOCS["install.md"])
    assert "first run only" in note and "first run only" in _flat(DOCS["install.md"])


def test_every_compare_command_of_the_docs_has_its_own_out_folder() -> None:
    """One folder per experiment: a later ``plot`` of a shared folder would mix every map."""
    texts = {
        "README.md": README,
        **{n: t for n, t in DOCS.items() if n not in ("changing_maps.md", "planning.md", "scaling.md", "real_maps.md")},
    }
    for name, text in texts.items():
        outs: dict[str, str] = {}
        for command in re.findall(r"sb3-iql compare [^\n]*(?:\\\n[^\n]*)*", text):
            found = re.search(r"--out (\S+)", command)
            if found is None:
                continue
            maps = re.search(r"--maps (\S+)|--scen (\S+)|--map (\S+)", command)
            key = maps.group(0) if maps else "S10,S20"
            assert outs.setdefault(found.group(1).rstrip("/"), key) == key, (name, command)
