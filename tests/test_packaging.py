"""What a non-editable install ships: every package of the source tree is listed in
pyproject.toml (a missing one installs without error and fails on first import)."""
import pytest

from tests.conftest import REPO

tomllib = pytest.importorskip("tomllib")  # Python 3.11+


def test_every_package_of_the_tree_is_listed_in_pyproject():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {init.parent.relative_to(REPO).as_posix().replace("/", ".")
             for top in ("stereo_cli", "export") for init in (REPO / top).rglob("__init__.py")}
    assert found and found <= listed, f"not in pyproject's packages: {sorted(found - listed)}"
