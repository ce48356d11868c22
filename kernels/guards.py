"""Guard codes: what ``error[1]`` holds when a kernel halts the run (docs/numerics.md §Guards).

The integrators record the first fired guard as ``error = [count, code, slot, step]``; the
host names the code (``warpfilm.simulation``) at its next check.
"""

#: a cell's force or moment is not finite
ERR_NONFINITE_FORCE = 1
#: a cell's velocity, position or director is not finite
ERR_NONFINITE_STATE = 2
#: a cell would move further than numerics.max_displacement in one step
ERR_DISPLACEMENT = 3
#: a gel particle's force is not finite
ERR_NONFINITE_GEL = 4
#: a gel particle has more unbonded neighbours within r_ex + skin than its Verlet-list row holds
ERR_GEL_PAIR_OVERFLOW = 5
