"""Warp kernels of warpfilm (layer 1: Warp code only, no imports from ``warpfilm``).

Every family of kernels is built by a memoised factory ``*_kernels(real)`` for one
floating-point type (``wp.float32`` or ``wp.float64``), so a run compiles only the
variants it uses. Modules: ``geometry`` (``@wp.func`` helpers and the cell-list query struct),
``contact`` (cell–cell), ``substrate`` (cell–plane); the gel in five: ``gel_network`` (the
network's structs and its build), ``gel_forces`` (springs, angles, virial), ``gel_exclusion``
(the excluded volume and its Verlet list),
``cell_gel`` (cell–gel contact), ``gel_motion`` (gel–glass, gel integration, compression ramp);
the cells' dynamics in three: ``integrator`` (noise, integration, drag virial), ``implicit``
(the coupled solve), ``population`` (growth, division, cell-list keys), joined as one
namespace by ``dynamics``; ``guards`` (the guard codes). Each family defines the ``@wp.struct`` of its kernels'
parameters; ``warpfilm.terms`` fills them from ``Parameters``. Installed as
``warpfilm.kernels``.
"""

import warp as _wp

#: the kernel modules; none needs gradients, so none generates the backward pass (half the
#: compile time of a module, on the CPU and the GPU alike; docs/numerics.md §Compilation)
MODULES = ("cell_gel", "contact", "dynamics", "gel_active", "gel_exclusion", "gel_forces", "gel_motion", "gel_network",
           "geometry", "guards", "implicit", "integrator", "population", "substrate")
for _name in MODULES:
    _wp.set_module_options({"enable_backward": False}, module=f"{__name__}.{_name}")
