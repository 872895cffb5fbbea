"""The code's layout as docs/architecture.md states it: layers that only look down, the
inference package without torch, and procedures written as steps of a screen or less."""
import ast

from tests.conftest import REPO

MAX_FUNCTION_LINES = 70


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
