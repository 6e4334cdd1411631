"""``fenics-membrane check MESH``: the counts of a good mesh (a bad one: test_run_input)."""

import json

from tests.cli.conftest import OFF_TETRA


def test_check_of_a_good_mesh_still_counts(tmp_path, capsys):
    from fenics_membrane import cli as cli_module

    mesh = tmp_path / "good.off"
    mesh.write_text(OFF_TETRA.format(v0="1 0 0"))
    assert cli_module.main(["check", str(mesh)]) == 0
    assert json.loads(capsys.readouterr().out) == {
        "mesh": str(mesh),
        "n_vertices": 4,
        "n_triangles": 4,
        "self_intersections": 0,
        "valid": True,
    }
