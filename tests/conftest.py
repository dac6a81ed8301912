import pytest

from nhtrack import ConstrainedPlant, GeometricController, ReducedPlant, ScipyIntegrator, simulate
from nhtrack.app.scenarios import get_scenario

TIGHT = ScipyIntegrator("DOP853", rtol=1e-11, atol=1e-12)


@pytest.fixture(scope="session")
def circle_runs():
    """Circle scenario on both plants at tight tolerance (shared by several tests)."""
    sc = get_scenario("circle")
    ctrl = GeometricController()
    out = {}
    for plant in (ReducedPlant(), ConstrainedPlant()):
        out[plant.name] = simulate(plant, ctrl, sc.reference, sc.start(5), 20.0, dt_out=0.01,
                                   integrator=TIGHT)
    return out


@pytest.fixture(scope="session", autouse=True)
def _codegen_cache(tmp_path_factory):
    """Generated modules go to a per-session folder, not the user's cache."""
    import os
    os.environ["NHTRACK_CACHE_DIR"] = str(tmp_path_factory.mktemp("codegen"))
    yield


@pytest.fixture(scope="session")
def compiled(_codegen_cache):
    from nhtrack.vehicles.symbolic.codegen import compiled_example
    return {name: compiled_example(name)[0] for name in ("auv", "unicycle", "knife_edge")}
