"""The cells' dynamics kernels as one family: the union of the namespaces of ``integrator``
(noise, ``integrate``, ``drag_virial``), ``implicit`` (the coupled solve, ``cg_*``) and
``population`` (growth, division, growth rates, cell-list keys), for the code that holds one
namespace for them all (``warpfilm.model.Model.kernels``).

docs/model.md eqs. (13)–(14) (ambient drag), (15)–(16) (substrate friction, as drag blocks from
``substrate``), (17) (Newton–Euler), §2 (growth and division), §8 (noise). Each module is a
``@functools.cache`` factory of ``real``; this one holds no kernel.
"""

import functools

from .implicit import implicit_kernels
from .integrator import integrator_kernels
from .population import population_kernels


@functools.cache
def dynamics_kernels(real):
    """The namespace of every dynamics kernel and struct for ``real`` (the three modules' together)."""

    class K:
        pass

    k = K()
    for family in (integrator_kernels(real), implicit_kernels(real), population_kernels(real)):
        for name, value in vars(family).items():
            setattr(k, name, value)
    return k
