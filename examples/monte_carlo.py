"""10,000 circle runs with random headings and +-30 % plant-parameter errors, on the compiled engine.

    python examples/monte_carlo.py
"""
import time

import numpy as np

from nhtrack import AUVParams, CircleReference, EngineOptions, GeometricController, ReducedPlant, compose, simulate_batch

# the closed loop fixes the structure; each run gets its own plant parameters (the controller keeps the nominal model)
loop = compose(ReducedPlant(), GeometricController(), CircleReference())
options = EngineOptions(rtol=5e-7, atol=1e-7)
t0 = time.perf_counter()
simulate_batch(loop, np.zeros((1, 5)), 0.1, options=options).metrics()     # compiles, or loads from the disk cache
print(f"compile / load: {time.perf_counter() - t0:.1f} s")
N = 10_000
rng = np.random.default_rng(2026)                       # explicit seed: same seed, same result
x0 = np.zeros((N, 5))
x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
names = ("m", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v", "D_r", "Izz")
rel = rng.uniform(-0.3, 0.3, (N, len(names)))
base = AUVParams()
rows = [loop.args_for(plant=ReducedPlant(base.perturbed(dict(zip(names, r))))) for r in rel]
t0 = time.perf_counter()
b = simulate_batch(loop, x0, 40.0, args=rows, dt_out=0.1, options=options)
m = b.metrics(t_transient=20.0, tol=0.05)
print(f"{N} runs in {time.perf_counter() - t0:.2f} s; all OK: {bool(b.ok.all())}")
q = np.percentile(m["rms_e1"], [50, 90, 99, 100])
print("steady-state RMS |e1| [m], percentiles 50/90/99/100:", np.array2string(q, precision=4))
