"""Force terms, updaters and controls: each declared effect builds one small object, and that
object is the only place where its parameters reach its kernels.

A term's ``bind(params, real, device, effects)`` builds the ``@wp.struct`` of its kernel
parameters from ``Parameters`` (fields named as the parameter fields: ``shell_modulus``, not
``e0``); the same object then provides every launch of those kernels:

- ``ops(model, state, acc, dt)``: the operations (argument-free callables: recorded Warp
  launches, grid builds) that add its forces [pN] and moments [pN·µm] on the cells and gel
  particles of ``state`` into the solver's accumulators ``acc`` (and its implicit blocks:
  friction drag, Δt × own stiffness);
- ``virial(model, state, w_int, w_vis)`` (pair and substrate terms): its part of the per-cell
  virial (docs/model.md eqs. 18–19), and ``gel_virial(model, state, w_gel)`` (gel network,
  cell–gel): its part of the per-gel-particle virial, launched eagerly at frames
  (``warpfilm.stress``);
- ``evaluate(...)`` (cell contact, substrate, cell–gel): the batch kernel of the evaluation API.

An updater's ``ops(model, state, acc, dt)`` changes the state after integration (growth,
division); a control's ``ops(model, state, control, dt)`` sets the time-varying inputs of the
step (the compression ramp). The solver records these once per buffer parity and replays
them every step, so an ordinary step does no argument packing and no host synchronisation.
Effects that are not declared are never built: nothing is allocated, compiled or launched.
``registry.EFFECTS`` names each effect, what it needs, its object and its parameter section.

One module per family, each with its terms' bindings, launches, virials and evaluation:

- ``base``: what every term uses — ``launch``, ``named``, ``hertz_stiffness``,
  ``flat_equilibrium_overlap``, ``gauss_legendre_unit``, the solver's ``Accumulators`` and
  warpfilm's spatial hash ``CellList``;
- ``contact``: cell–cell contact (``CellContact``);
- ``substrate``: the glass under the cells (``Substrate``);
- ``dynamics``: noise (``Noise``) and growth and division (``Growth``);
- ``gel``: the gel's terms — excluded volume, network, gel on glass, cell–gel, the
  compression control — and the pure functions of the gel parameters that the builder
  ``warpfilm.gel`` shares (``pair_slots``, ``gel_equilibrium_overlap``);
- ``registry``: the effects (``Effect``, ``EFFECTS``, ``DEFAULT_EFFECTS``), their checks
  and ``build_terms``.

This package re-exports nothing: import each name from the module that defines it.
"""
