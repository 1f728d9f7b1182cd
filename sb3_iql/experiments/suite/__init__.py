"""Scenario suites (``sb3-iql suite``, docs/suites.md): many queries of one map, each trained to its certified
optimum by a fresh learner or by one learner that carries the map from query to query.

* :mod:`~sb3_iql.experiments.suite.queries`: a map and its ``.scen`` rows (each checked) or seeded queries,
  and the selection (:func:`load_suite`, :func:`select`);
* :mod:`~sb3_iql.experiments.suite.records`: the learner's settings (:class:`Learner`), the rows' ids and
  checks, the store (:class:`SuiteStore`);
* :mod:`~sb3_iql.experiments.suite.run`: the runs, resume and checkpoints (:func:`run_suite`);
* :mod:`~sb3_iql.experiments.suite.report`: summary, CSV, figure.

Example::

    from sb3_iql.experiments.suite import Learner, load_suite, run_suite, suite_rows

    suite = load_suite(scen="tests/data/movingai/random-32-32-10-random-1.scen")
    store = run_suite(suite, Learner(), "results-suite", modes=("carried", "fresh"))
    rows = suite_rows(suite, Learner(), store, "carried")
"""

from sb3_iql.experiments.suite.queries import Suite, SuiteQuery, load_suite, select
from sb3_iql.experiments.suite.records import MODES, Learner, SuiteStore
from sb3_iql.experiments.suite.report import figure, summary, write_reports
from sb3_iql.experiments.suite.run import run_suite, suite_rows

__all__ = [
    "MODES",
    "Learner",
    "Suite",
    "SuiteQuery",
    "SuiteStore",
    "figure",
    "load_suite",
    "run_suite",
    "select",
    "suite_rows",
    "summary",
    "write_reports",
]
