"""The contact map's fast paths against its general stencil loop (the reference).

The general loop visits every node of each sample's stencil (gathered coordinates, double
precision); on a grid of straight node lines (a plane, a cylinder along its axis) the contact map
visits only each stencil row's interval of nodes within the tool's radius, from the roots of the
row's quadratic, and on a plane or a cylinder it finds each sample's nearest node along each grid
axis instead of in a k-d tree. Both must give the same hits and so the same maps: within 1e-9 of
the field's maximum (rounding of the sums) and every metric within 1e-9 relative.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CELLS, contact_cell, perturbed

import robotpolish.analysis.contact as contact
from robotpolish.analysis import ContactModel, ToolMotion, contact_map, surface_grid
from robotpolish.cell.parse import load_cell
from robotpolish.planning.toolpath import build_toolpath

FIELDS = ("removal", "dwell", "contact_time", "tool_wear")


def _cell(tmp_path, part: str, direction: str = "x", process: dict | None = None):
    return contact_cell(tmp_path, part, direction, process, passes=3)


def _reference(monkeypatch, motion, grid, tool, model):
    with monkeypatch.context() as m:
        m.setattr(contact, "_row_lines", lambda *a, **k: None)  # every group through the general loop
        return contact_map(motion, replace(grid, lattice=None), tool, model)  # nearest nodes by k-d tree


@pytest.mark.parametrize("part,direction,process", [
    ("plate", "x", None), ("plate", "y", {"force": 20}), ("cylinder", "x", None),
    ("cylinder", "x", {"force": 20, "preston": 1e-7}), ("cylinder", "y", None)])
def test_fast_contact_map_equals_the_general_loop(tmp_path, monkeypatch, part, direction, process):
    cell = _cell(tmp_path, part, direction, process)
    grid = surface_grid(cell)
    model = ContactModel.from_cell(cell)
    motion = perturbed(ToolMotion.from_toolpath(build_toolpath(cell)))
    fast = contact_map(motion, grid, cell.tool, model)
    ref = _reference(monkeypatch, motion, grid, cell.tool, model)
    assert ref.metrics["contact_time_s"] > 0
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max(), name
    for key, value in ref.metrics.items():
        assert fast.metrics[key] == pytest.approx(value, rel=1e-9, abs=1e-300, nan_ok=True), key
    assert np.array_equal(fast.region, ref.region)


@pytest.mark.parametrize("part,direction", [("plate", "x"), ("cylinder", "x"), ("cylinder", "y")])
def test_nearest_nodes_equal_the_k_d_tree(tmp_path, part, direction):
    from scipy.spatial import cKDTree

    cell = _cell(tmp_path, part, direction)
    grid = surface_grid(cell)
    assert grid.lattice is not None
    motion = perturbed(ToolMotion.from_toolpath(build_toolpath(cell)), seed=1)
    rng = np.random.default_rng(2)
    P = np.concatenate([motion.positions, motion.positions + rng.normal(0, 0.02, motion.positions.shape)])
    flat_valid = np.flatnonzero(grid.valid.ravel())
    d, i = cKDTree(grid.points.reshape(-1, 3)[flat_valid]).query(P)
    got = grid.nearest_nodes(P)
    d_got = np.linalg.norm(grid.points.reshape(-1, 3)[got] - P, axis=1)
    assert np.allclose(d_got, d, rtol=0, atol=1e-15)  # the nearest (ties aside: the same distance)
    assert np.mean(got == flat_valid[i]) > 0.999


def test_row_lines_of_plane_and_cylinder_only(tmp_path):
    plane = surface_grid(_cell(tmp_path, "plate"))
    cyl = surface_grid(_cell(tmp_path, "cylinder"))
    assert contact._row_lines(plane, True) is not None and contact._row_lines(plane, False) is not None
    # the cylinder's carrier runs along its axis (a = x): straight lines of nodes along a only
    assert contact._row_lines(cyl, True) is not None and contact._row_lines(cyl, False) is None
    sphere = load_cell(CELLS / "knee.yaml")
    assert contact._row_lines(surface_grid(sphere), True) is None


@pytest.mark.parametrize("tau", [0.02, 0.1033, 2.0])
def test_servoj_ends_equal_the_recurrence(tau):
    """The blocked solution of the servoj lag model against its step-by-step recurrence."""
    from robotpolish.outputs.exporters.controller import servoj_ends, servoj_path

    rng = np.random.default_rng(3)
    n = 5000
    t = np.cumsum(np.r_[0.0, np.full(n - 2, 0.008), 0.005])
    t[1000:1010] += np.linspace(0, 0.01, 10)  # an uneven stretch
    t = np.maximum.accumulate(t)
    r = np.cumsum(rng.normal(0, 0.01, (n, 6)), axis=0)
    q0 = r[0] + 0.1
    ref = np.empty_like(r)
    ref[0] = q0
    e = np.exp(-np.diff(t) / tau)
    for k in range(1, n):
        ref[k] = r[k] + (ref[k - 1] - r[k]) * e[k - 1]
    got = servoj_ends(t, r, q0, tau)
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    tq = np.linspace(t[0], t[-1], 7777)
    assert np.allclose(servoj_path(t, r, q0, tau, tq), servoj_path(t, r, q0, tau, tq, ref), rtol=0, atol=1e-12)
