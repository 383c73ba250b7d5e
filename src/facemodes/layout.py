"""The package's layout, declared once: its sub-packages in pipeline order and the rule their imports follow, read
from the source (ast), for tests/test_layout.py and for the workflow's code inputs (workflow/rules/common.smk)."""

import ast
import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent

# Data flows one way: a stage imports only from the stages before it and from io/ (the file formats), never from
# a later one; io/ imports no stage.
STAGES = ("io", "capture", "measure", "surface", "fem", "coding", "report", "live")
# Imported by any stage (io/ included); they import no stage themselves.
BASE = ("__init__", "config", "progress", "threads", "layout")
# The adapters: they may import every stage, and no module of the package imports them.
FRONT = ("cli", "info", "scripting")


def module_name(path: Path, root: Path = PACKAGE) -> str:
    """'measure.track' for ROOT/measure/track.py, 'measure' for ROOT/measure/__init__.py."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts.pop()
    return ".".join(parts)


def modules(root: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package under `root`, by its name relative to the package."""
    return {module_name(p, root): p for p in sorted(root.rglob("*.py")) if "__pycache__" not in p.parts}


def _resolve(name: str, known: dict, is_package: bool, node: ast.ImportFrom) -> list[str]:
    """The package modules an `from ... import ...` statement in module `name` reaches."""
    if node.level:
        base = [] if name == "__init__" else name.split(".") if is_package else name.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
        target = ".".join(base + ([node.module] if node.module else []))
    elif node.module and (node.module == "facemodes" or node.module.startswith("facemodes.")):
        target = node.module[len("facemodes."):] if node.module != "facemodes" else ""
    else:
        return []
    found = []
    for alias in node.names:  # `from . import track` names a module, `from .track import Track` an object
        sub = f"{target}.{alias.name}" if target else alias.name
        if sub in known:
            found.append(sub)
        elif target in known:
            found.append(target)
        elif target == "":
            found.append("__init__")
    return found


def imports(root: Path = PACKAGE) -> dict[str, set[str]]:
    """{module: the package modules it imports}, from the source: module level and inside functions alike. Read
    once per state of the files (their paths, sizes and modification times): the workflow asks for every rule's
    code at each start, and parsing the package each time cost Snakemake most of its start-up."""
    known = modules(root)
    state = tuple((name, path.stat().st_mtime_ns, path.stat().st_size) for name, path in known.items())
    return {name: set(targets) for name, targets in _imports(Path(root), state).items()}


@functools.lru_cache(maxsize=8)
def _imports(root: Path, state: tuple) -> dict[str, frozenset[str]]:
    known = modules(root)
    graph = {}
    for name, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        targets = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                targets.update(_resolve(name, known, path.name == "__init__.py", node))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("facemodes."):
                        sub = alias.name[len("facemodes."):]
                        if sub in known:
                            targets.add(sub)
        targets.discard(name)
        graph[name] = frozenset(targets)
    return graph


def stage_of(name: str) -> str:
    """The stage a module belongs to, or the top-level module's own name (a BASE or FRONT module)."""
    return name.split(".")[0]


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import against the layout, one line each."""
    order = {stage: i for i, stage in enumerate(STAGES)}
    found = []
    for a, targets in sorted(graph.items()):
        sa = stage_of(a)
        for b in sorted(targets):
            sb = stage_of(b)
            if sb == sa or sb in BASE or sa in FRONT:
                continue
            if sb in FRONT:
                found.append(f"{a} imports {b}: no module imports the adapters ({', '.join(FRONT)})")
            elif sa in BASE:
                found.append(f"{a} imports {b}: a base module ({', '.join(BASE)}) imports no stage")
            elif sb not in order:
                found.append(f"{a} imports {b}: {sb} is not a declared stage")
            elif sa not in order:
                found.append(f"{a} is not in a declared stage")
            elif sa == "io":
                found.append(f"{a} imports {b}: io imports no stage")
            elif sb != "io" and order[sb] > order[sa]:
                found.append(f"{a} imports {b}: {sa} comes before {sb} in the pipeline")
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def code_files(*entry: str, root: Path = PACKAGE) -> list[str]:
    """The source files of the package modules `entry` ('measure.calibrate', ...) and of every package module they
    import, directly or not: what the result of a workflow rule that runs them depends on."""
    graph = imports(root)
    files = modules(root)
    seen, todo = set(), list(entry)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        if name not in files:
            raise KeyError(f"{name}: no such module in {root}")
        seen.add(name)
        todo.extend(graph[name])
        # a package's __init__ runs whenever one of its modules is imported
        parent = name.rsplit(".", 1)[0] if "." in name else "__init__"
        todo.append(parent)
    return sorted(str(files[name]) for name in seen)


def script_modules(script: Path, root: Path = PACKAGE) -> list[str]:
    """The package modules a script outside the package (a workflow script) imports: `from facemodes.measure import
    calibrate` names 'measure.calibrate'."""
    known = modules(root)
    tree = ast.parse(Path(script).read_text(), str(script))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and not node.level:
            found.update(_resolve("__main__", known, False, node))
        elif isinstance(node, ast.Import):
            found.update(a.name[len("facemodes."):] for a in node.names
                         if a.name.startswith("facemodes.") and a.name[len("facemodes."):] in known)
    return sorted(found)
