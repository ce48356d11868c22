"""The base of the analysis results (``warpfilm.analysis``, ``warpfilm.interface``,
``warpfilm.profiles``): read-only arrays and properties that raise until ``.compute`` has run. A
module of its own so that the interface and the analysis import it without importing each other."""
from __future__ import annotations

import functools

import numpy as np


def _ro(a):
    a = np.asarray(a)
    a = a.view()
    a.flags.writeable = False
    return a


class _Result:
    def _need(self):
        if not getattr(self, "_done", False):
            raise RuntimeError(f"{type(self).__name__}: call .compute(frame) first")


def _computed_property(fn):
    """A result of ``.compute`` as a read-only property that raises until ``.compute`` has
    run (freud's ``_computed_property``)."""

    @functools.wraps(fn)
    def get(self):
        self._need()
        return fn(self)

    return property(get)
