"""The package's data flow runs one way (STYLE.md): a module imports only modules before it."""
import ast
import pathlib

PKG = pathlib.Path(__file__).resolve().parents[1] / "fenics_membrane"
# pipeline order; errors/params/compat may be imported by anyone
ORDER = ["surface", "intersection", "remesh", "curvature", "slice", "analysis", "classify", "mesh", "forms",
         "model", "container", "proximity", "contact", "hinge", "order_parameter", "scheme", "solver", "acceleration", "stepper", "io", "plot", "figures",
         "simulation", "parallel", "sweep", "phase_diagram", "named_states", "stability", "profile", "status", "cli"]
FREE = {"errors", "params", "compat", "__init__"}


def local_imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                yield node.module.split(".")[0]
            else:
                yield from (a.name for a in node.names)


def test_imports_flow_one_way():
    bad = []
    for path in PKG.glob("*.py"):
        name = path.stem
        if name in FREE:
            continue
        assert name in ORDER, f"new module {name}: place it in the pipeline ORDER"
        for dep in local_imports(path):
            if dep in FREE:
                continue
            if dep not in ORDER or ORDER.index(dep) >= ORDER.index(name):
                bad.append(f"{name} imports {dep}")
    assert not bad, bad


def test_numpy_geometry_does_not_import_dolfinx():
    for name in ["surface", "intersection", "remesh", "curvature", "slice", "analysis", "classify", "container",
                 "proximity", "contact", "hinge", "plot", "figures"]:
        path = PKG / f"{name}.py"
        if path.exists():
            assert "dolfinx" not in {n.split(".")[0] for n in _all_imports(path)}, name


def _all_imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module
