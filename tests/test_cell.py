"""Cell file v1: every kind of bad input ends with exit status 2 and names the key."""

import pytest
from conftest import CELLS

from robotpolish.cell.parse import load_cell
from robotpolish.cli import main


def test_example_cells_load_in_si():
    cell = load_cell(CELLS / "knee.yaml")
    assert cell.tool.radius == pytest.approx(0.016)
    assert cell.pattern.pitch == pytest.approx(0.0025)
    assert cell.workpiece.pose.xyz[0] == pytest.approx(0.65)
    assert cell.workpiece.surface.file.name == "condyle.stl"
    assert cell.export.formats == ("csv", "urscript", "sinumerik")


def test_units_metres(cell_file):
    cell = load_cell(cell_file({"units": "m", "tool.radius": 0.016, "tool.length": 0.032, "tool.penetration": 0.0002,
                                "pattern.R": 0.012, "pattern.a": 0.006, "pattern.pitch": 0.0025}))
    assert cell.tool.radius == pytest.approx(0.016) and cell.pattern.R == pytest.approx(0.012)


@pytest.mark.parametrize("changes,key", [
    ({"pattern.colour": "red"}, "pattern.colour"),                       # unknown key
    ({"tool.radius": "large"}, "tool.radius"),                          # wrong type
    ({"pattern.pitch": None}, "pattern.pitch"),                          # missing key
    ({"tool.radius": -16}, "tool.radius"),                              # negative radius
    ({"pattern.R": 0}, "pattern.R"),                                    # R <= 0
    ({"pattern.type": "zigzag"}, "pattern.type"),                       # unknown pattern type
    ({"workpiece.surface": {"type": "mesh", "file": "missing.stl"}}, "workpiece.surface.file"),  # missing mesh
    ({"obstacles": [{"name": "t", "type": "box", "size": [1, 2]}]}, "obstacles[0].size"),
    ({"export.formats": ["csv", "gcode"]}, "export.formats[1]"),
    ({"tool.penetration": 20}, "tool.penetration"),
    ({"carrier.passes": 9}, "carrier.passes"),                          # does not fit on the plate
])
def test_bad_input_exits_2_naming_the_key(cell_file, capsys, tmp_path, changes, key):
    path = cell_file(changes)
    assert main(["toolpath", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_line_numbers_and_file_named(tmp_path, capsys):
    text = (CELLS / "plate.yaml").read_text().replace("  R: 12", "  R: -12")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    line = next(i for i, l in enumerate(text.splitlines(), 1) if l.startswith("  R: -12"))
    assert main(["toolpath", str(bad), "-o", str(tmp_path / "o")]) == 2
    assert f"bad.yaml:{line}: pattern.R" in capsys.readouterr().err


def test_missing_cell_file_and_usage(tmp_path, capsys):
    assert main(["toolpath", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "o")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    assert main(["toolpath"]) == 2
    assert main([]) == 2


def test_failed_run_leaves_previous_output(tmp_path, cell_file):
    out = tmp_path / "out"
    assert main(["toolpath", str(cell_file()), "-o", str(out)]) == 0
    before = (out / "toolpath.csv").read_bytes()
    assert main(["toolpath", str(cell_file({"pattern.R": -1})), "-o", str(out)]) == 2
    assert (out / "toolpath.csv").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_defaults_are_si(cell_file):
    cell = load_cell(cell_file({"process.approach": None, "process.clearance": None, "carrier.margin": None}))
    assert cell.process.approach == pytest.approx(0.02)
    assert cell.process.clearance == pytest.approx(0.1)
    assert cell.carrier.margin == 0.0
