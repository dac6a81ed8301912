"""Tune the gains with a study from Python: k1 x k3 on a grid, random initial headings and
+-20 % yaw-drag errors per run, then rank the gain pairs with pandas.

Needs ``nhtrack[study]`` and ``nhtrack[pandas]``. Run: ``python examples/study_api.py [OUT_DIR]``.
Interrupt it and run it again: the finished chunks are kept.
"""
import sys
from pathlib import Path

from nhtrack.studies.runner import run_study, save_study_figures

out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "study_api_out")
study = {
    "study": {"name": "gain_tuning", "design": "random", "n": 4000, "seed": 7, "chunk": 500,
              "t_final": 30.0, "dt_out": 0.05, "t_transient": 20.0, "tol": 0.05},
    "scenario": {"reference": "circle", "plant": "constrained"},
    "vary": {
        "gains.k1": {"values": [0.5, 1.0, 2.0, 4.0]},
        "gains.k3": {"values": [10.0, 25.0, 50.0, 100.0]},
        "x0.theta0": {"range": [-3.0, 3.0]},
        "plant.D_r": {"range": [-0.2, 0.2]},
    },
    "plot": [{"type": "heatmap", "x": "gains.k1", "y": "gains.k3", "metric": "rms_e1", "agg": "median",
              "title": "median steady RMS |e1| [m] under +-20 % yaw-drag error"}],
}

out_dir.mkdir(parents=True, exist_ok=True)
res = run_study(study, out_dir / "gain_tuning.parquet", progress=True)
print(res.summary())
df = res.to_pandas()
table = (df.groupby(["gains.k1", "gains.k3"])
           .agg(rms_median=("rms_e1", "median"), rms_p95=("rms_e1", lambda s: s.quantile(0.95)),
                settle_median=("settling_time", "median"), max_thrust=("max_u1", "max"),
                failed=("status", lambda s: int((s != "OK").sum())))
           .sort_values("rms_p95"))
print(table.head(8).to_string(float_format=lambda x: f"{x:.4g}"))
for f in save_study_figures(res, out_dir):
    print(f"wrote {f}")
