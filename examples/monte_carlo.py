"""10,000 circle runs with random headings and +-30 % plant-parameter errors, on the compiled engine.

    python examples/monte_carlo.py
"""
import time

import numpy as np

from nhtrack import AUVParams, CircleReference
from nhtrack.sim.fast import EngineOptions, simulate_batch, warm_up

print(f"compile / load: {warm_up():.1f} s")
N = 10_000
rng = np.random.default_rng(2026)                       # explicit seed: same seed, same result
x0 = np.zeros((N, 5))
x0[:, 2] = rng.uniform(-np.pi, np.pi, N)
names = ("m", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v", "D_r", "Izz")
rel = rng.uniform(-0.3, 0.3, (N, len(names)))
base = AUVParams()
plant = np.array([base.perturbed(dict(zip(names, r))).to_array() for r in rel])
t0 = time.perf_counter()
b = simulate_batch(x0, 40.0, plant_params=plant, controller_params=base, reference=CircleReference(),
                   dt_out=0.1, options=EngineOptions(rtol=5e-7, atol=1e-7))
m = b.metrics(t_transient=20.0, tol=0.05)
print(f"{N} runs in {time.perf_counter() - t0:.2f} s; all OK: {bool(b.ok.all())}")
q = np.percentile(m["rms_e1"], [50, 90, 99, 100])
print("steady-state RMS |e1| [m], percentiles 50/90/99/100:", np.array2string(q, precision=4))
