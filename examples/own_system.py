"""Bring your own nonholonomic system: a unicycle pushed by gravity on a slope (knife edge).

Derive it symbolically, test integrability, print the reduction, compile it and drive
it with the paper's controller.

    python examples/own_system.py
"""
import sympy as sp

from nhtrack import CircleReference, GeometricController, simulate
from nhtrack.model.codegen import compile_model
from nhtrack.model.integrability import integrability
from nhtrack.model.reduction import reduce
from nhtrack.model.symbolic import NonholonomicSystem
from nhtrack.sim import SymbolicPlant

x, y, phi = sp.symbols("x y phi", real=True)
g, alpha = sp.symbols("g alpha", positive=True)
blade = NonholonomicSystem([x, y, phi], A=[[sp.sin(phi), -sp.cos(phi), 0]],
                           C=[[sp.cos(phi), 0], [sp.sin(phi), 0], [0, 1]],
                           F=[g * sp.sin(alpha), 0, 0], name="my_knife_edge")
print(integrability(blade.A, blade.q))
red = reduce(blade)
print(red.pretty())
model = compile_model(red)
params = {"g": 9.81, "alpha": 0.2}
res = simulate(SymbolicPlant(model, params), GeometricController(model=model.bind(params)),
               CircleReference(), [0, 0, 0, 0, 0], 20.0)
print(res.summary())
