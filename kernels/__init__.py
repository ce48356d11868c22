"""Warp kernels of warpfilm (layer 1: Warp code only, no imports from ``warpfilm``).

Every family of kernels is built by a memoised factory ``*_kernels(real)`` for one
floating-point type (``wp.float32`` or ``wp.float64``), so a run compiles only the
variants it uses. Modules: ``geometry`` (``@wp.func`` helpers only), ``contact`` (cell–cell),
``substrate`` (cell–plane), ``dynamics`` (integration, noise, growth, division).
"""
