"""The published numbers of *Adaptive Path-Planning for Autonomous Robots: A UCH-Enhanced Q-Learning
Approach* (Liu, Wang, Wang, Liu; arXiv:2501.05411), as data: Tables 7–14.

Kept as printed, including where the tables disagree with each other or with the text (docs/paper.md
lists each case): Table 13's Q-learning row on 10×10 (η 165, d 155) is not Table 9's (157, 147),
and the text's "20.11 %" for IQL on 20×20 is 23.11 % by Table 14. :mod:`sb3_iql.paper.reproduction` sets
our measurements beside these.
"""

from __future__ import annotations

#: Table 7, "IQL algorithms parameter settings" (the chosen value first; the table lists the others tried)
TABLE_7: dict[str, str] = {
    "Learning rate (α)": "0.3",
    "Discount factor (γ)": "0.95",
    "Q-Table Initializations": "4.5598/11.5598/9.3397/7.5598 (9.3397 chosen, §4.2)",
    "ρ0 in the optimized reward function": "0.156/0.0156/0.016/0.01056 (0.016 chosen, §4.2)",
    "Convergence target": "0.25",
    "Convergence Iterations Average": "10",
}

#: Table 8, the authors' machine
TABLE_8: dict[str, str] = {
    "Processor": "Intel(R) Core(TM) i5-8265U CPU @ 1.60GHz",
    "RAM": "8.00 GB",
    "System type": "64-bit operating system, x64-based processor",
    "Simulation software": "MATLAB R2022a",
}

#: Tables 9–11: map → rows ``(variant, distance, η, d, e)``; a and b use the Euclidean raw reward (eq. 2)
TABLES_9_11: dict[str, list[tuple[str, str, int, int, float]]] = {
    "S10": [
        ("a", "euclidean", 157, 147, 2543.26),
        ("b", "euclidean", 143, 133, 2680.80),
        ("c", "chebyshev", 137, 127, 2674.77),
        ("c", "manhattan", 145, 135, 2666.29),
        ("d", "chebyshev", 133, 123, 2726.95),
        ("d", "manhattan", 142, 132, 2686.52),
    ],
    "S20": [
        ("a", "euclidean", 486, 476, 8794.61),
        ("b", "euclidean", 430, 420, 9210.92),
        ("c", "chebyshev", 426, 416, 9156.23),
        ("c", "manhattan", 432, 422, 9150.13),
        ("d", "chebyshev", 376, 366, 9594.86),
        ("d", "manhattan", 408, 398, 9395.92),
    ],
    "S30": [
        ("a", "euclidean", 779, 769, 14096.71),
        ("b", "euclidean", 732, 722, 14526.66),
        ("c", "chebyshev", 725, 715, 14712.74),
        ("c", "manhattan", 729, 719, 14549.21),
        ("d", "chebyshev", 707, 697, 14849.47),
        ("d", "manhattan", 713, 703, 14743.75),
    ],
}

#: Table 12: (distance, metric) → the improvement of d over a per map, in percent, as printed
TABLE_12: dict[tuple[str, str], dict[str, float]] = {
    ("chebyshev", "eta"): {"S10": 15.29, "S20": 22.63, "S30": 9.24},
    ("chebyshev", "d"): {"S10": 16.33, "S20": 23.11, "S30": 9.36},
    ("chebyshev", "e"): {"S10": 7.23, "S20": 9.11, "S30": 5.34},
    ("manhattan", "eta"): {"S10": 9.55, "S20": 16.05, "S30": 8.47},
    ("manhattan", "d"): {"S10": 10.21, "S20": 16.39, "S30": 8.58},
    ("manhattan", "e"): {"S10": 5.63, "S20": 6.84, "S30": 4.59},
}

#: J of Table 12's Chebyshev rows (the mean of the three terms; the abstract of the journal version
#: quotes these as the gains over Q-learning)
TABLE_12_J: dict[str, float] = {"S10": 12.95, "S20": 18.28, "S30": 7.98}

#: Tables 13 (10×10) and 14 (20×20): rows ``(algorithm, η, d, e)``; "a" and "d" are the paper's variants
TABLES_13_14: dict[str, list[tuple[str, int, int, float]]] = {
    "S10": [
        ("a", 165, 155, 2543.26),
        ("d", 133, 123, 2726.95),
        ("fiql", 144, 134, 2688.18),
        ("ppql", 141, 131, 2694.95),
        ("dfql", 149, 139, 2597.78),
        ("qmabc", 146, 136, 2622.12),
    ],
    "S20": [
        ("a", 486, 476, 8794.61),
        ("d", 376, 366, 9594.86),
        ("fiql", 406, 396, 9297.78),
        ("ppql", 392, 382, 9322.12),
        ("dfql", 427, 417, 9367.78),
        ("qmabc", 415, 405, 9372.12),
    ],
}

#: §4.3's text: the reduction of d against Q-learning, in percent, per map and algorithm (as printed)
TEXT_D_REDUCTION: dict[str, dict[str, float]] = {
    "S10": {"d": 20.65, "fiql": 13.55, "ppql": 15.48, "dfql": 10.32, "qmabc": 12.26},
    "S20": {"d": 20.11, "fiql": 16.81, "ppql": 19.75, "dfql": 12.39, "qmabc": 14.92},
}


def paper_row(table: str, map_name: str, algo: str, distance: str = "-") -> tuple[int, int, float] | None:
    """``(η, d, e)`` of one row of Tables 9–11 (``table="9-11"``) or 13–14 (``"13-14"``), or None."""
    if table == "9-11":
        for variant, dist, eta, d, e in TABLES_9_11.get(map_name, []):
            if variant == algo and (distance in ("-", dist) or variant in "ab"):
                return eta, d, e
        return None
    if table == "13-14":
        for name, eta, d, e in TABLES_13_14.get(map_name, []):
            if name == algo:
                return eta, d, e
        return None
    raise ValueError(f"unknown table {table!r}; valid: 9-11, 13-14")
