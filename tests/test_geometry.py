import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fsi.errors import ParameterError
from fsi.geometry import softwing as sw
from fsi.geometry.meshing import mesh_from_gmsh, snap_quantum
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


def _soft_wing_mesh(scramble: bool):
    """The soft-wing section's mesh; ``scramble``: gmsh's nodes and elements numbered in
    another order and a few coordinates moved by 4 units in the last place of the section's
    chord, as another process may give them (measured: 1e-14 m on a 4.6 m domain)."""
    sec = sw.SoftWingSection()
    rng = np.random.default_rng(7)

    def build(model):
        sec.build_gmsh(model, 4e-3)
        if not scramble:
            return
        tags, xyz, _ = model.mesh.getNodes()  # those of the cells first, as gmsh has them
        in_cells = np.isin(tags, np.concatenate(model.mesh.getElements(2)[2]))
        new = np.empty_like(tags)
        new[in_cells] = rng.permutation(np.sort(tags)[: in_cells.sum()])
        new[~in_cells] = rng.permutation(np.sort(tags)[in_cells.sum():])
        model.mesh.renumberNodes(tags, new)
        tags, xyz, par = model.mesh.getNodes(2, -1, includeBoundary=False)
        # nodes whose snapped coordinates such moves cannot change: a move across the middle
        # between two multiples of the quantum (a chance of 1e-3 per coordinate) is not undone
        q = snap_quantum(model.mesh.getNodes()[1].reshape(-1, 3))
        far = np.all(np.abs(np.modf(np.abs(xyz.reshape(-1, 3)) / q)[0] - 0.5) > 0.01, axis=1)
        for i in rng.choice(np.flatnonzero(far), 20, replace=False):
            moved = xyz[3 * i: 3 * i + 3] + rng.choice([-4, 4], 3) * np.spacing(sec.chord_m)
            model.mesh.setNode(int(tags[i]), moved.tolist(), par[2 * i: 2 * i + 2].tolist())
        for dim, tag in model.getEntities():
            types, elements, _ = model.mesh.getElements(dim, tag)
            for etype, e in zip(types, elements, strict=True):
                model.mesh.reorderElements(int(etype), tag, rng.permutation(len(e)).tolist())

    return mesh_from_gmsh(build, MPI.COMM_WORLD, 2)


def test_a_mesh_does_not_depend_on_how_gmsh_numbered_it():
    """gmsh's numbering and storage order, which differ between processes, do not reach
    dolfinx: the same geometry, dofs and tags bit for bit (number_canonically, snap)."""
    plain, scrambled = _soft_wing_mesh(False), _soft_wing_mesh(True)
    a, b = plain.mesh, scrambled.mesh
    assert a.geometry.x.shape == b.geometry.x.shape
    assert np.array_equal(a.geometry.x, b.geometry.x)
    assert np.array_equal(a.geometry.dofmaps[0], b.geometry.dofmaps[0])
    for tags in ("cell_tags", "facet_tags"):
        ta, tb = getattr(plain, tags), getattr(scrambled, tags)
        assert np.array_equal(ta.indices, tb.indices) and np.array_equal(ta.values, tb.values)
    Va, Vb = (fem.functionspace(m, ("Lagrange", 2)) for m in (a, b))
    assert np.array_equal(Va.tabulate_dof_coordinates(), Vb.tabulate_dof_coordinates())
