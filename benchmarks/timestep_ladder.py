"""Time-step ladder: where does each integrator stop being stable on a real colony?

Grows the default colony to 40 cells (implicit scheme), then restarts that configuration
with each integrator and a ladder of steps and runs 3000 steps (explicit) or 2 h (implicit),
reporting ok or the guard that stopped it.

    python benchmarks/timestep_ladder.py
"""
import json
import time
from pathlib import Path

import warpfilm as wf
from warpfilm.runner import build_scene
from warpfilm.scene import load_scene


def restart(s, effects, box, **num):
    p = wf.Parameters(numerics=wf.NumericsParams(**num))
    m = wf.Model(p, effects, box, device="cpu")
    sim = wf.Simulation(m, capacity=256)
    sim.add_cells(s["position"], s["director"], s["length"], ids=s["id"])
    return m, sim


def main():
    sc = load_scene("colony", ["run.stop_count=40"])
    model, sim = build_scene(sc, device="cpu")
    sim.run(40000, stop_count=40)
    s = sim.state.to_numpy()
    est = wf.stability_estimate(wf.Parameters(numerics=wf.NumericsParams(integrator="explicit")), model.effects)
    rows = []
    print(f"colony of {len(s['id'])} cells; explicit estimate dt_crit = {est.dt_crit:.4g} s")
    print(f"{'integrator':>10} {'dt [s]':>10} {'dt/dt_crit':>10} {'result':>8}  wall [s]")
    ladder = [("explicit", f * est.dt_crit, 3000) for f in (0.125, 0.25, 0.5, 1.0, 2.0)]
    ladder += [("implicit", dt, int(7200 / dt)) for dt in (0.36, 3.6, 36.0, 360.0)]
    for integ, dt, nsteps in ladder:
        guard = {"max_displacement": 0.05} if integ == "explicit" else {}
        m, sim2 = restart(s, model.effects, model.box, integrator=integ, time_step=dt, **guard)
        t0 = time.perf_counter()
        try:
            sim2.step(nsteps)
            sim2.check()
            res = "ok"
        except wf.SimulationError as e:
            res = "stopped"
            print("   ", str(e)[:150])
        wall = time.perf_counter() - t0
        rows.append({"integrator": integ, "dt": dt, "ratio": dt / est.dt_crit, "result": res, "steps": nsteps, "wall_s": wall})
        print(f"{integ:>10} {dt:10.4g} {dt / est.dt_crit:10.3g} {res:>8}  {wall:.1f}")
    out = Path("benchmarks/results/timestep_ladder.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"dt_crit_explicit": est.dt_crit, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
