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


# Each entry of the one configuration -> arguments mapping, and the function that takes those arguments.
_ENTRY_POINTS = {
    "measure_neutral": ("facemodes.measure.reconstruct", "measure_neutral"),
    "measure_take": ("facemodes.measure.track", "measure_take"),
    "measure_sequence": ("facemodes.measure.track", "measure_sequence"),
    "repair_file": ("facemodes.surface.repair", "repair_file"),
    "transfer_file": ("facemodes.surface.repair", "transfer_file"),
    "project": ("facemodes.coding.projection", "project"),
    "fit_model_file": ("facemodes.coding.model_fit", "fit_model_file"),
    "write_dataset": ("facemodes.capture.phantom", "write_dataset"),
    "register_file": ("facemodes.surface.registration", "register_file"),
    "read_live": ("facemodes.live.session", "read_live"),
}


def test_the_config_mapping_names_real_arguments_and_real_keys():
    import importlib
    import inspect

    from facemodes import config

    assert set(config.ARGUMENTS) == set(_ENTRY_POINTS)
    for entry, (module, name) in _ENTRY_POINTS.items():
        parameters = inspect.signature(getattr(importlib.import_module(module), name)).parameters
        for argument, key in config.ARGUMENTS[entry].items():
            assert argument in parameters, f"{module}.{name} has no argument {argument}"
            config.key_schema(key)  # raises on a key the schema does not have
    # The mapping reads a validated configuration: every key is there with its schema default.
    defaults = config.validate({})
    assert config.arguments(defaults, "measure_neutral")["radius"] == config.default("measure.subset_radius_px")


def test_defaults_live_in_the_schema_only():
    """A stage's default for a configured argument is the schema's, not a second number in the code."""
    import importlib
    import inspect

    from facemodes import config

    for entry, (module, name) in _ENTRY_POINTS.items():
        parameters = inspect.signature(getattr(importlib.import_module(module), name)).parameters
        for argument, key in config.ARGUMENTS[entry].items():
            default = parameters[argument].default
            if default is not inspect.Parameter.empty and default is not None:  # None: not given
                schema_default = config.default(key)
                if isinstance(schema_default, list):
                    schema_default = tuple(schema_default)
                assert default == schema_default, f"{module}.{name}({argument}={default!r}) but {key} " \
                                                       f"defaults to {config.default(key)!r} in the schema"


def test_every_dotted_facemodes_path_in_docs_and_code_names_something_that_exists():
    """A module that moved leaves its old path in prose: every dotted path from facemodes written in the docs, the
    README, docstrings and comments (package, scripts, workflow, benchmarks, tests) must import and resolve; file
    names such as facemodes.yaml are not paths."""
    import importlib
    import re

    root = layout.PACKAGE.parents[1]
    pattern = re.compile(r"(?<![\w./-])facemodes(?:\.[A-Za-z_]\w*)+")
    file_names = {"yaml", "inp", "h5", "json", "ply", "log"}

    def resolves(name):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):
            try:
                found = importlib.import_module(".".join(parts[:i]))
            except ImportError:
                continue
            try:
                for attribute in parts[i:]:
                    found = getattr(found, attribute)
            except AttributeError:
                return False
            return True
        return False

    files = [root / "README.md", *sorted((root / "ci").iterdir())] + [
        p for folder in ("docs", "src", "scripts", "workflow", "bench", "tests") for p in sorted((root / folder).rglob("*"))
        if p.suffix in (".md", ".py", ".rst", ".smk", ".yaml")]
    stale = [f"{p.relative_to(root)}:{n}: {m.group(0)}" for p in files
             for n, line in enumerate(p.read_text().splitlines(), 1) for m in pattern.finditer(line)
             if m.group(0).rsplit(".", 1)[-1] not in file_names and not resolves(m.group(0))]
    assert len(files) > 50 and stale == []


# Each workflow script and the command of its stage go through one file-level function of the package (the rule's
# script on the left, the function on the right); scripts without a command (gathering, accuracy, figures) are not
# stages a user runs alone.
DOORS = {"calibrate": "calibrate_folder", "reconstruct": "measure_neutral", "track": "measure_take",
         "repair": "repair_file", "transfer": "transfer_file", "modes": "modes_file", "fit_model": "fit_model_file",
         "calculix_deck": "deck_file", "project": "project_file", "statistics": "statistics_files",
         "recognition": "recognition_file", "synthesis": "avatar_files", "phantom": "write_dataset",
         "template": "template_file", "register": "register_file", "carry": "carry_file",
         "population_face": "population_face_file", "population_takes": "population_takes_file",
         "population_coordinates": "project_file",
         "population_recognition": "population_recognition_file", "track_sequence": "measure_sequence",
         "series": "project_file", "plot_series": "series_figure_file",
         "replay": "replay_files"}


def test_each_stage_has_one_door_that_the_command_line_and_its_workflow_script_both_call():
    """The door of each stage is called by both cli.py and the rule's script, and neither reads an input or writes an
    output file of the stage itself (io's read_ and write_ functions belong behind the door)."""
    import ast

    root = layout.PACKAGE.parents[1]

    def calls(path):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                names.add(f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", ""))
        return names

    cli = calls(layout.PACKAGE / "cli.py")
    wrong = []
    for script, door in DOORS.items():
        called = calls(root / "scripts" / f"{script}.py")
        if door not in called:
            wrong.append(f"scripts/{script}.py does not call {door}")
        if door not in cli:
            wrong.append(f"cli.py does not call {door}")
        # (The fitted model is configuration, which the command line takes as --config: read_fragment may stay.)
        wrong += [f"scripts/{script}.py calls {name} itself" for name in sorted(called)
                  if name.startswith(("read_", "write_")) and name not in (door, "read_fragment")]
    assert wrong == []


LONGEST_FUNCTION = 120  # lines: a longer one holds steps that can be named and read apart


def test_no_function_in_the_package_is_longer_than_a_page():
    import ast

    long = [f"{path.relative_to(layout.PACKAGE.parent)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} "
            "lines)" for path in layout.modules().values() for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > LONGEST_FUNCTION]
    assert long == []
