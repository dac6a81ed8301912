"""Bring your own nonholonomic system: a unicycle pushed by gravity on a slope (knife edge).

Derive it symbolically, test integrability, print the reduction, compile it and drive
it with the paper's controller.

    python examples/own_system.py
"""
import sympy as sp

from nhtrack import CircleReference, GeometricController, simulate
from nhtrack.vehicles.symbolic.codegen import compile_model
from nhtrack.vehicles.symbolic.integrability import integrability
from nhtrack.vehicles.symbolic.plants import SymbolicPlant
from nhtrack.vehicles.symbolic.reduction import reduce
from nhtrack.vehicles.symbolic.system import NonholonomicSystem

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
