"""Robustness on every reference family, not only the circle (docs/robust.md §7): writes the study files and runs them.

Each study: 60 s from rest at the origin on the constrained plant (6), the paper's gains, steady RMS |e1|
over the last 10 s ([50, 60] s), DP5 at rtol 1e-7 / atol 1e-9. The references: the circle, the lemniscate,
the rounded square (smooth: its corners are four odd harmonics, so they stay in the window) and two
formula references, slow (1.5-2.1 m/s) and fast (1.4-5.6 m/s, accelerating hard):

* ``mc``: 1,000 vehicles with every parameter the law assumes (m, l, Izz, the three added masses, the
  three drags) off by an independent uniform relative error in [-e, e], e = 0.3 and 0.5, seed 20261220
  (the same draws for every law);
* ``current``: the nominal vehicle in a current of 0.3 m/s in 8 directions, constant, or 0.2 m/s plus a
  0.1 m/s part turning at 0.1 rad/s (rate 0.01 m/s^2);
* ``sideslip``: the unconstrained plant, the hand-position laws ``sideslip`` and ``sideslip_eso``, 200
  vehicles with D_v and Y_vdot off by up to 30 % and the rest by up to 20 %, in still water and in a
  0.2 m/s cross current, on the circle, the lemniscate and both formulas.

Usage::

    python studies/every_reference.py OUTDIR [--laws eso,robust,geometric] [--n 1000] [--kinds mc,current,sideslip]

It prints one Markdown table per kind; the study files and results stay in OUTDIR (a study run again
resumes where it stopped).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

REFERENCES = {
    "circle": 'reference = "circle"',
    "lemniscate": 'reference = "lemniscate"',
    "square": 'reference = "square"',
    "slow": 'reference = { expr = ["6*sin(0.25*t)", "3*sin(0.5*t)"] }',
    "fast": 'reference = { expr = ["5*sin(0.7*t) + sin(2.1*t)", "5*cos(0.7*t) - cos(2.1*t)"] }',
}
PARAMETERS = ("m", "l", "Izz", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v", "D_r")
#: the sideslip study's errors: the sway model's by up to 30 %, the rest by up to 20 %
SWAY_ERRORS = {p: 0.3 if p in ("D_v", "Y_vdot") else 0.2 for p in PARAMETERS}
CURRENT = ('current = { expr = ["(0.3 - d)*cos(b) + d*sin(0.1*t)", "(0.3 - d)*sin(b) + d*cos(0.1*t)"], '
           'params = { b = 0.0, d = 0.0 } }')

HEAD = """[study]
name = "{name}"
design = "{design}"
{size}
seed = 20261220
chunk = 500
t_final = 60.0
dt_out = 0.05
t_transient = 50.0
tol = 1e-2

[scenario]
{reference}
plant = "{plant}"
controller = "{law}"

[engine]
method = "dp5"                 # the method of the findings in docs/robust.md §7 (0.8 defaults to vern7)
rtol = 1e-7
atol = 1e-9
"""


def study_text(law: str, ref: str, kind: str, n: int, err: float = 0.3) -> str:
    """One study file: the Monte-Carlo over parameter errors, the sideslip Monte-Carlo (``err`` its cross
    current [m/s]), or the grid over currents."""
    if kind in ("mc", "sideslip"):
        name, errors, plant, base = f"{law}_{ref}_mc{round(err * 100)}", dict.fromkeys(PARAMETERS, err), \
            "constrained", ""
        if kind == "sideslip":
            name, errors, plant = f"{law}_{ref}_sideslip{round(err * 100)}", SWAY_ERRORS, "unconstrained"
            base = f"\n[base]\noptions = {{ current = [0.0, {err}] }}\n"
        head = HEAD.format(name=name, design="random", size=f"n = {n}", reference=REFERENCES[ref], law=law,
                           plant=plant)
        vary = "\n".join(f'"plant.{p}" = {{ range = [{-e}, {e}] }}' for p, e in errors.items())
        return head + base + "\n[vary]\n" + vary + "\n"
    head = HEAD.format(name=f"{law}_{ref}_current", design="grid", size="", reference=REFERENCES[ref], law=law,
                       plant="constrained")
    directions = ", ".join(repr(float(b)) for b in np.arange(8) * np.pi / 4)
    return (head + f"\n[base]\noptions = {{ {CURRENT} }}\n\n[vary]\n"
            f'"current.b" = {{ values = [{directions}] }}\n"current.d" = {{ values = [0.0, 0.1] }}\n')


def run(out: Path, law: str, ref: str, kind: str, n: int, err: float = 0.3) -> pd.DataFrame:
    stem = f"{law}_{ref}_{kind}{round(err * 100) if kind != 'current' else ''}"
    toml = out / f"{stem}.toml"
    toml.write_text(study_text(law, ref, kind, n, err))
    subprocess.run([sys.executable, "-m", "nhtrack", "study", str(toml), "--out", str(out / f"{stem}.parquet"),
                    "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    return pd.read_parquet(out / f"{stem}.parquet")


def mc_table(out: Path, laws: list[str], n: int) -> str:
    rows = ["| law | error | reference | median RMS | p99 RMS | max RMS | median final | peak thrust / paper's: "
            "median, p99, max | failed |", "|---|---|---|---|---|---|---|---|---|"]
    for err in (0.3, 0.5):
        for ref in REFERENCES:
            paper = run(out, "geometric", ref, "mc", n, err).set_index("run")
            for law in laws:
                d = paper if law == "geometric" else run(out, law, ref, "mc", n, err).set_index("run")
                r, ratio = d["rms_e1"], d["max_u1"] / paper["max_u1"]
                rows.append(f"| {law} | ±{round(err * 100)} % | {ref} | {r.median():.3g} | {r.quantile(0.99):.3g} | "
                            f"{r.max():.3g} | {d['final_e1'].median():.3g} | {ratio.median():.3f}, "
                            f"{ratio.quantile(0.99):.3f}, {ratio.max():.3f} | {int((d['status'] != 'OK').sum())} |")
    return "\n".join(rows)


def current_table(out: Path, laws: list[str]) -> str:
    rows = ["| law | reference | constant 0.3 m/s: worst RMS, worst final | varying (0.01 m/s²): worst RMS, "
            "worst final |", "|---|---|---|---|"]
    for ref in REFERENCES:
        for law in laws:
            d = run(out, law, ref, "current", 0)
            parts = [d[d["current.d"] == v] for v in (0.0, 0.1)]
            rows.append(f"| {law} | {ref} | " + " | ".join(f"{p['rms_e1'].max():.3g}, {p['final_e1'].max():.3g}"
                                                         for p in parts) + " |")
    return "\n".join(rows)


def sideslip_table(out: Path, n: int) -> str:
    rows = ["| law | reference | still water: median, p99, max | 0.2 m/s cross current: median, p99, max | peak "
            "thrust, median, max [N] |", "|---|---|---|---|---|"]
    for ref in ("circle", "lemniscate", "slow", "fast"):
        for law in ("sideslip", "sideslip_eso"):
            parts = [run(out, law, ref, "sideslip", n, c) for c in (0.0, 0.2)]
            cells = [f"{d['rms_e1'].median():.3g}, {d['rms_e1'].quantile(0.99):.3g}, {d['rms_e1'].max():.3g}"
                     for d in parts]
            rows.append(f"| {law} | {ref} | {cells[0]} | {cells[1]} | {parts[0]['max_u1'].median():.4g}, "
                        f"{max(d['max_u1'].max() for d in parts):.4g} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--laws", default="eso,robust,geometric")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--kinds", default="mc,current,sideslip")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    laws = a.laws.split(",")
    kinds = a.kinds.split(",")
    if "mc" in kinds:
        print(mc_table(a.out, laws, a.n), flush=True)
    if "current" in kinds:
        print(current_table(a.out, laws), flush=True)
    if "sideslip" in kinds:
        print(sideslip_table(a.out, min(a.n, 200)), flush=True)


if __name__ == "__main__":
    main()
