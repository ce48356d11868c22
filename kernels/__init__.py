"""Warp kernels of warpfilm (layer 1: Warp code only, no imports from ``warpfilm``).

Every family of kernels is built by a memoised factory ``*_kernels(real)`` for one
floating-point type (``wp.float32`` or ``wp.float64``), so a run compiles only the
variants it uses. Modules: ``geometry`` (``@wp.func`` helpers and the cell-list query struct),
``contact`` (cell–cell), ``substrate`` (cell–plane), ``gel`` (network, gel–glass, cell–gel,
gel integration, compression ramp), ``dynamics`` (integration, noise, growth, division),
``guards`` (the guard codes). Each family defines the ``@wp.struct`` of its kernels'
parameters; ``warpfilm.terms`` fills them from ``Parameters``. Installed as
``warpfilm.kernels``.
"""
