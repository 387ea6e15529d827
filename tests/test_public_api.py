"""The public face: re-exports from their homes, no attribute shadowing a module, the folders'
layering (each imports only the folders before it in the pipeline), the version."""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import pathlib
import pkgutil
import types

import pytest

import jaxvis as jv

ROOT = pathlib.Path(jv.__file__).parent
#: The pipeline, in order: a folder may import only itself and the folders before it.
LAYERS = ("_types", "_xla", "kinematics", "vision", "scene", "motion", "planning", "analysis", "batch", "figures", "paper", "studies",
          "bench", "cli")


def _modules():
    for info in pkgutil.walk_packages([str(ROOT)], prefix="jaxvis."):
        if not info.name.endswith(".__main__"):  # running it is the command line
            yield importlib.import_module(info.name)


def test_version_comes_from_the_package_metadata():
    assert jv.__version__ == importlib.metadata.version("jaxvis")


def test_every_exported_name_exists_and_functions_live_in_their_home():
    for name in jv.__all__:
        obj = getattr(jv, name)
        if isinstance(obj, types.ModuleType):
            assert obj.__name__.startswith("jaxvis."), name
        elif hasattr(obj, "__module__") and callable(obj):
            assert obj.__module__.startswith("jaxvis."), (name, obj.__module__)
    assert {"ik", "servo", "plan", "plan_batch", "PlanConfig", "ServoConfig", "Status"} <= set(jv.__all__)


def test_no_public_attribute_shadows_a_module():
    """``jaxvis.X`` for a submodule ``X`` is that module, in every package (a function re-exported
    under a module's name hides the module; the tests once needed importlib to reach one)."""
    for mod in _modules():
        if not hasattr(mod, "__path__"):
            continue
        for info in pkgutil.iter_modules(mod.__path__):
            attr = getattr(mod, info.name, None)
            if attr is not None:
                assert isinstance(attr, types.ModuleType), f"{mod.__name__}.{info.name} is {attr!r}, not the module"
    assert callable(jv.ik) and callable(jv.servo)  # the top level's functions: no module of that name there
    assert not (ROOT / "ik.py").exists() and not (ROOT / "servo.py").exists()


def _imports(path: pathlib.Path) -> set:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.startswith("jaxvis."):
            out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out |= {a.name.split(".")[1] for a in node.names if a.name.startswith("jaxvis.")}
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: relative import; jaxvis uses absolute imports")
    return out


@pytest.mark.parametrize("layer", LAYERS)
def test_each_folder_imports_only_the_folders_before_it(layer):
    paths = [ROOT / f"{layer}.py"] if (ROOT / f"{layer}.py").exists() else sorted((ROOT / layer).rglob("*.py"))
    allowed = set(LAYERS[: LAYERS.index(layer) + 1])
    for path in paths:
        bad = _imports(path) - allowed
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}, which come later in the pipeline"


def test_the_core_folders_never_compile():
    """kinematics .. analysis are pure single-instance JAX: no ``jax.jit`` (the host edge compiles)."""
    for layer in ("kinematics", "vision", "motion", "planning", "scene", "analysis"):
        for path in (ROOT / layer).rglob("*.py"):
            assert "jax.jit" not in path.read_text(), path


def test_no_module_re_exports_at_its_bottom():
    for path in ROOT.rglob("*.py"):
        tree = ast.parse(path.read_text())
        seen_def = False
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                seen_def = True
            elif seen_def and isinstance(node, (ast.Import, ast.ImportFrom)):
                raise AssertionError(f"{path}: import after the definitions (line {node.lineno})")


def test_status_lives_in_a_leaf_module():
    from jaxvis.planning import status

    assert jv.Status is status.Status
    assert _imports(ROOT / "planning" / "status.py") == set()
