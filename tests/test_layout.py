"""The package's layout, read from its imports: no circle, and data flowing one way through the stages in pipeline
order (facemodes.layout declares the order); and the checker itself, run on a copy of the package with a bad
import, must catch it."""

import shutil
from pathlib import Path

from facemodes import layout


def test_the_package_has_no_import_circle():
    assert layout.cycles(layout.imports()) == []


def test_every_import_follows_the_pipeline_order():
    assert layout.violations(layout.imports()) == []


def test_every_module_sits_in_a_declared_stage_or_is_a_declared_top_level_module():
    top = set(layout.STAGES) | set(layout.BASE) | set(layout.FRONT)
    assert sorted({layout.stage_of(m) for m in layout.modules()} - top) == []
    assert set(layout.STAGES) <= {m for m in layout.modules() if "." not in m}  # each stage is a package


def test_no_module_imports_another_modules_private_names():
    import ast

    found = []
    for name, path in layout.modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("facemodes")):
                found += [f"{name}: {node.module}.{a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert found == []


def _copy(tmp_path) -> Path:
    root = tmp_path / "facemodes"
    shutil.copytree(layout.PACKAGE, root, ignore=shutil.ignore_patterns("__pycache__", "data"))
    return root


def test_the_checker_catches_an_import_from_a_later_stage(tmp_path):
    root = _copy(tmp_path)
    calibrate = root / "measure" / "calibrate.py"
    calibrate.write_text(calibrate.read_text() + "\n\ndef _late():\n    from ..fem import shell\n")
    assert layout.violations(layout.imports(root)) == [
        "measure.calibrate imports fem.shell: measure comes before fem in the pipeline"]
    assert layout.cycles(layout.imports(root)) == []


def test_the_checker_catches_io_importing_a_stage_and_a_circle(tmp_path):
    root = _copy(tmp_path)
    atomic = root / "io" / "atomic.py"
    atomic.write_text(atomic.read_text() + "\nfrom facemodes.measure import calibrate  # noqa\n")
    graph = layout.imports(root)
    assert "io.atomic imports measure.calibrate: io imports no stage" in layout.violations(graph)
    assert any({"io.atomic", "measure.calibrate"} <= set(c) for c in layout.cycles(graph))


def test_the_checker_catches_a_stage_importing_an_adapter(tmp_path):
    root = _copy(tmp_path)
    track = root / "measure" / "track.py"
    track.write_text(track.read_text() + "\nfrom .. import cli  # noqa\n")
    assert "measure.track imports cli: no module imports the adapters (cli, info, scripting)" in \
        layout.violations(layout.imports(root))


def test_the_code_a_module_depends_on_follows_its_imports():
    files = {str(Path(f).relative_to(layout.PACKAGE)) for f in layout.code_files("measure.calibrate")}
    assert {"measure/calibrate.py", "measure/__init__.py", "__init__.py"} <= files
    assert not any(f.startswith(("capture/", "fem/", "coding/", "report/")) for f in files)
    fem = {str(Path(f).relative_to(layout.PACKAGE)) for f in layout.code_files("fem.modal_basis")}
    assert {"fem/shell.py", "fem/eigen.py"} <= fem
