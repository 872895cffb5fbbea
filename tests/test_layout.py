"""The code's layout as docs/architecture.md states it: layers that only look down, no
import circle, the inference package without torch, procedures written as steps of a screen
or less, and modules of one concept (400 lines at most)."""
import ast

from tests.conftest import REPO

MAX_FUNCTION_LINES = 70
MAX_MODULE_LINES = 400
# stereo_cli's rooms, lowest first (docs/architecture.md, "What each folder may import"): a
# room imports only rooms of lower layers ("__init__" is the public API, stereo_cli itself).
LAYERS = [
    {"errors", "metrics"},
    {"colormap", "consistency", "io"},
    {"confidence", "cameras"},
    {"network", "ros", "viewer"},
    {"methods", "evaluation"},
    {"runs"},
    {"commands", "__init__"},
    {"cli"},
]


def modules(package: str):
    for path in sorted((REPO / package).rglob("*.py")):
        yield path, ast.parse(path.read_text(), str(path))


def imported(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_only_the_command_layer_imports_the_commands():
    upward = [str(path.relative_to(REPO)) for path, tree in modules("stereo_cli")
              if not (path.name == "cli.py" or "commands" in path.parts)
              and any(name.startswith("stereo_cli.commands") for name in imported(tree))]
    assert upward == []


def test_the_inference_package_never_imports_torch_or_the_training_side():
    offenders = [str(path.relative_to(REPO)) for path, tree in modules("stereo_cli")
                 if any(name.split(".")[0] in ("torch", "export") for name in imported(tree))]
    assert offenders == []


def test_no_function_is_longer_than_a_screen():
    long = [f"{path.relative_to(REPO)}:{node.name} ({node.end_lineno - node.lineno + 1})"
            for package in ("stereo_cli", "export") for path, tree in modules(package)
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == []


def test_the_layout_page_names_every_subpackage():
    page = (REPO / "docs" / "architecture.md").read_text()
    packages = sorted(p.parent.name for p in (REPO / "stereo_cli").glob("*/__init__.py"))
    assert packages and all(f"{name}/" in page for name in packages)


def test_the_model_card_is_a_page_and_the_log_is_its_own_document():
    card = (REPO / "models" / "MODEL_CARD.md").read_text()
    assert len(card.splitlines()) <= 250
    assert "docs/experiments.md" in card and (REPO / "docs" / "experiments.md").is_file()


def module_name(path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(tree: ast.AST, known: set[str]) -> set[str]:
    """The modules of `known` a module imports, `from package import module` included."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:  # a submodule, or a name of the module
                submodule = f"{node.module}.{alias.name}"
                found.add(submodule if submodule in known else node.module)
    return found & known


def import_graph(*packages: str) -> dict[str, set[str]]:
    trees = {module_name(path): tree for package in packages for path, tree in modules(package)}
    return {name: imported_modules(tree, set(trees)) - {name} for name, tree in trees.items()}


def room(module: str) -> str:
    """stereo_cli.methods.sgbm -> 'methods'; stereo_cli -> '__init__'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_room_is_in_one_layer():
    rooms = {room(name) for name in import_graph("stereo_cli")}
    placed = [name for layer in LAYERS for name in layer]
    assert sorted(placed) == sorted(set(placed)) and rooms <= set(placed), rooms - set(placed)


def test_rooms_import_only_lower_layers():
    layer_of = {name: depth for depth, layer in enumerate(LAYERS) for name in layer}
    upward = sorted(f"{module} -> {target}" for module, targets in import_graph("stereo_cli").items()
                    for target in targets
                    if room(target) != room(module)
                    and layer_of[room(target)] >= layer_of[room(module)])
    assert upward == []


def test_no_import_circle():
    """No module reaches itself through imports (at the top or inside a function), in the
    inference package or the training side."""
    graph = import_graph("stereo_cli", "export")
    circles, state = [], {}

    def visit(module, path):
        state[module] = "open"
        for target in sorted(graph[module]):
            if state.get(target) == "open":
                circles.append(" -> ".join(path[path.index(target):] + [target]))
            elif target not in state:
                visit(target, path + [target])
        state[module] = "done"
    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert circles == []


def test_no_module_is_longer_than_one_concept():
    long = [f"{path.relative_to(REPO)} ({len(path.read_text().splitlines())})"
            for package in ("stereo_cli", "export") for path, _ in modules(package)
            if len(path.read_text().splitlines()) > MAX_MODULE_LINES]
    assert long == []
