"""``fenics-membrane analyse``: a truncated summary gives one line."""

import meshio

from fenics_membrane.geometry import surface
from tests.cli.conftest import main_error


def test_analyse_of_a_truncated_summary_gives_one_line(tmp_path, capsys):
    x, c = surface.icosphere(1)
    meshio.write(str(tmp_path / "shape.vtu"), meshio.Mesh(x, [("triangle", c)]))
    (tmp_path / "summary.json").write_text('{"e_b": 1.0, "a"')
    code, line = main_error(capsys, "analyse", str(tmp_path))
    assert code == 2 and line.startswith(
        f"fenics-membrane: error: {tmp_path / 'summary.json'} is unreadable (truncated?): "
    )
