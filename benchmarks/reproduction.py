"""Figures of docs/reproduction.md from the study workspaces: a thin wrapper over
``warpfilm.reproduce.figures`` (the claim analyses live in the package; ``warpfilm reproduce
--report`` writes the same figures with docs-ready tables).

    python benchmarks/reproduction.py [--root studies] [--ws NAME=DIR ...] [--tables DIR] [--out docs/img] [--claims 2 4]
"""
from __future__ import annotations

import sys

from warpfilm.reproduce.figures import CLAIMS, main  # noqa: F401  (CLAIMS: the claims and their studies)

if __name__ == "__main__":
    sys.exit(main())
