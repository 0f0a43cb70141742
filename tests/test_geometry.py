import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fsi.errors import ParameterError
from fsi.geometry import softwing as sw
from fsi.geometry.meshing import mesh_from_gmsh
from fsi.geometry.naca import half_thickness, naca4


def test_naca_thickness_and_edges():
    x = np.linspace(0, 1, 20001)
    yt = half_thickness(x, 0.12, closed_te=False)
    assert 2 * yt.max() == pytest.approx(0.12, rel=2e-3)  # t is the maximum thickness
    assert x[np.argmax(yt)] == pytest.approx(0.30, abs=0.01)
    assert half_thickness(1.0, 0.12, closed_te=True) == pytest.approx(0.0, abs=1e-12)
    assert 2 * half_thickness(1.0, 0.12, closed_te=False) == pytest.approx(0.00252, rel=1e-3)
    prof = naca4("naca0016", 50, chord=0.23)
    assert prof.chord == pytest.approx(0.23)
    assert np.allclose(prof.upper[:, 1], -prof.lower[:, 1])
    assert len(prof.loop()) == 2 * 50  # closed TE: no repeated points


def test_cambered_naca_mean_line():
    prof = naca4("naca2412", 200)
    mid = 0.5 * (prof.upper + prof.lower)
    i = np.argmax(mid[:, 1])
    assert mid[i, 1] == pytest.approx(0.02, abs=2e-4)
    assert mid[i, 0] == pytest.approx(0.4, abs=0.02)


@pytest.mark.parametrize("kwargs, name", [
    ({"pla_thickness_m": 0.012}, "pla_thickness_m"),
    ({"chamber_start_x_over_c": 0.15}, "chamber_start_x_over_c"),
    ({"skin_thickness_m": 0.012}, "skin_thickness_m"),
    ({"pla_end_x_over_c": 0.6}, "pla_end_x_over_c"),
    ({"chord_m": -1.0}, "chord_m"),
    ({"rib_thickness_m": 0.05}, "rib_thickness_m"),
])
def test_section_refuses_bad_dimensions(kwargs, name):
    with pytest.raises(ParameterError) as err:
        sw.SoftWingSection(**kwargs)
    assert err.value.name == name
    assert "allowed" in str(err.value)


def test_section_mesh_areas_and_groups():
    """Meshed area = profile area aft of the insert - cavity areas (exact polygon areas)."""
    sec = sw.SoftWingSection()
    md = mesh_from_gmsh(lambda m: sec.build_gmsh(m, 2e-3), MPI.COMM_WORLD, 2)
    assert {"silicone", "pla", "clamp", "wetted", "chamber_upper", "chamber_lower"} <= set(
        md.physical_groups)
    area = md.mesh.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * ufl.dx(domain=md.mesh))))
    c, xi = sec.chord_m, sec.insert_x_over_c * sec.chord_m
    x = np.linspace(xi, c, 20001)
    body = np.trapezoid(2 * sec.half_thickness(x), x)
    cavities = 0.0
    for a, b in sec.cell_extents_m():
        xs = np.linspace(a, b, 4001)
        cavities += 2 * np.trapezoid(sec.chamber_roof(xs) - sec.chamber_floor_m, xs)
    assert area == pytest.approx(body - cavities, rel=2e-3)
    pla = md.mesh.comm.allreduce(fem.assemble_scalar(fem.form(
        1.0 * ufl.dx(domain=md.mesh, subdomain_data=md.cell_tags)(sw.PLA))))
    assert pla == pytest.approx(sec.pla_thickness_m * (sec.pla_end_x_over_c * c - xi), rel=1e-9)
