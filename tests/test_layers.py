"""The layers of docs/architecture.md: no module imports from a layer above its own, and no import cycle."""

import ast
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[1] / "src" / "pycpm"

#: Bottom to top, as docs/architecture.md draws them: a module may import from its own layer and those below.
LAYERS = [
    ("base", ["pycpm.particles", "pycpm.parallel", "pycpm.io"]),
    ("numerics", ["pycpm.neighbours", "pycpm.operators", "pycpm.linalg"]),
    ("physics", ["pycpm.physics"]),
    ("case", ["pycpm.case", "pycpm.cases"]),
    ("setup", ["pycpm.generation", "pycpm.motion", "pycpm.probes"]),
    (
        "run",
        [
            "pycpm.stepping",
            "pycpm.decomposition",
            "pycpm.ranks",
            "pycpm.checkpoint",
            "pycpm.outputs",
            "pycpm.simulation",
            "pycpm.study",
            "pycpm.plots",
            "pycpm.bench",
            "pycpm.validation",
            "pycpm.cli",
            "pycpm.__init__",
        ],
    ),
]


def layer_of(module: str) -> int:
    """Index in LAYERS of the layer holding ``module`` (a dotted name); KeyError for one no layer names."""
    for index, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return index
    if module == "pycpm":
        return len(LAYERS) - 1
    raise KeyError(module)


def imports_of(source: str, module: str) -> list[tuple[str, bool]]:
    """The pycpm modules that ``source`` (the text of ``module``) imports, each with whether at module level."""
    found = []
    tree = ast.parse(source)
    top_level = {id(node) for node in tree.body}
    package = module if module.endswith("__init__") else module.rsplit(".", 1)[0]
    package = package.removesuffix(".__init__")
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            names = [f"{base}.{alias.name}" for alias in node.names] if base == "pycpm" else [base]
        else:
            continue
        found += [(name, id(node) in top_level) for name in names if name.split(".")[0] == "pycpm"]
    return found


def crossings(modules: dict[str, str]) -> list[str]:
    """Every import in ``modules`` ({dotted name: source}) from a layer above the importer's, as text."""
    bad = []
    for module, source in modules.items():
        own = layer_of(module)
        for target, _ in imports_of(source, module):
            if layer_of(target) > own:
                bad.append(f"{module} ({LAYERS[own][0]}) imports {target} ({LAYERS[layer_of(target)][0]})")
    return bad


def _package_modules() -> dict[str, str]:
    modules = {}
    for path in SOURCE.rglob("*.py"):
        dotted = ".".join(("pycpm",) + path.relative_to(SOURCE).with_suffix("").parts)
        modules[dotted] = path.read_text()
    return modules


def _resolve(name: str, modules: dict[str, str]) -> str | None:
    """The module (or package __init__) that an imported dotted ``name`` is, or lies in."""
    while name:
        for candidate in (name, name + ".__init__"):
            if candidate in modules:
                return candidate
        name = name.rpartition(".")[0]
    return None


def test_every_module_has_a_layer():
    unplaced = []
    for module in _package_modules():
        try:
            layer_of(module)
        except KeyError:
            unplaced.append(module)
    assert not unplaced, f"modules in no layer of docs/architecture.md: {unplaced}"


def test_no_import_crosses_the_layers_upwards():
    assert crossings(_package_modules()) == []


def test_no_import_cycle_at_module_level():
    modules = _package_modules()
    graph = {
        module: {_resolve(t, modules) for t, top in imports_of(source, module) if top} - {None, module}
        for module, source in modules.items()
    }
    # A package's __init__ importing its own submodules is how packages re-export; not a cycle of concern.
    for module in graph:
        if module.endswith(".__init__"):
            graph[module] = {t for t in graph[module] if not t.startswith(module.removesuffix("__init__"))}
    state, cycle = {}, []

    def visit(node, path):
        state[node] = "open"
        for target in sorted(graph[node]):
            if state.get(target) == "open":
                cycle.append(path[path.index(target) :] + [target])
            elif target not in state:
                visit(target, path + [target])
        state[node] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not cycle, f"import cycles: {cycle}"


@pytest.mark.parametrize(
    "module, source",
    [
        ("pycpm.physics.step", "from pycpm.case.schema import Case\n"),
        ("pycpm.neighbours", "def f():\n    import pycpm.physics.air\n"),
        ("pycpm.case.loader", "from pycpm import simulation\n"),
    ],
)
def test_a_back_import_is_caught(module, source):
    assert len(crossings({module: source})) == 1


def test_imports_within_and_below_a_layer_pass():
    assert crossings({"pycpm.physics.step": "from pycpm.neighbours import find_neighbours\nimport numpy\n"}) == []
    assert crossings({"pycpm.simulation": "from pycpm.physics.step import TimeStepper\n"}) == []
