"""Solid solver against known rates, closed forms and published benchmarks."""

import pytest

from fsi.solid import benchmarks as bm


def _study(**kw):
    return [bm.manufactured(n, **kw) for n in (4, 8, 16)]


def test_manufactured_p2_compressible_rates():
    res = _study(kappa=3.0, formulation="displacement", degree=2)
    assert min(bm.rates(res, "L2")) >= 2.8
    assert min(bm.rates(res, "H1")) >= 1.8


def test_mixed_keeps_rates_nearly_incompressible_where_p1_locks():
    mixed = _study(kappa=1e4, formulation="mixed", degree=2)
    assert min(bm.rates(mixed, "L2")) >= 2.8
    assert min(bm.rates(mixed, "H1")) >= 1.8
    # Displacement-only P1: optimal (L2 ~ 2) when compressible, degraded at kappa/mu = 1e4.
    p1_soft = _study(kappa=3.0, formulation="displacement", degree=1)
    p1_locked = _study(kappa=1e4, formulation="displacement", degree=1)
    assert bm.rates(p1_soft, "L2")[-1] >= 1.95
    assert bm.rates(p1_locked, "L2")[-1] < 1.8
    assert p1_locked[-1]["L2"] > 1.2 * p1_soft[-1]["L2"]


def test_cook_membrane_tip_displacement():
    res = bm.cook_membrane(8)
    assert res["uy_tip_m"] == pytest.approx(res["reference_uy_m"], rel=0.01)


def test_thick_cylinder_inner_radius_closed_form():
    res = bm.thick_cylinder(8, 16)
    assert res["a_m"] == pytest.approx(res["reference_a_m"], rel=0.005)
    assert res["b_m"] == pytest.approx(res["reference_b_m"], rel=0.005)
