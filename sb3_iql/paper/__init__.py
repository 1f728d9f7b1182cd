"""The paper's published numbers (Tables 7-14), their re-run under the paper's presets, and the report
docs/reproduction.md (``sb3-iql reproduce``).

Layer 11 of 12: may import every layer up to ``experiments``.
"""
