"""The developer page matches the code: every module in its layer table, no upward import, named files exist."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "chainode"
PAGE = ROOT / "docs" / "developer.rst"


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def package_modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py") if p.name != "__main__.py"}


def layers() -> dict[str, int]:
    """Module -> layer index, from the table of the developer page."""
    text = PAGE.read_text(encoding="utf-8")
    table = text.split("Layers\n------", 1)[1].split("Data flow", 1)[0]
    rows = [line for line in table.splitlines() if line and not line.startswith("=")][1:]  # no header
    modules = package_modules()
    out, layer = {}, -1
    for line in rows:
        if not line.startswith(" "):
            layer += 1
        for name in re.findall(r"``([\w.]+)``", line):
            if name == "__init__":
                out.setdefault("chainode", layer)
                continue
            for candidate in (f"chainode.{name}", f"chainode.solvers.{name}", f"chainode.sweeps.{name}",
                              f"chainode.reduced.{name}"):
                if candidate in modules:
                    out.setdefault(candidate, layer)
                    break
    return out


def imports_of(path: Path, name: str) -> set[str]:
    """Modules of the package that ``path`` imports (at the top or inside functions)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")
            base = base[:len(base) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
            if node.module:
                out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)
    return out


def test_every_module_of_the_package_is_in_the_layer_table():
    faces = {"chainode.solvers", "chainode.sweeps", "chainode.reduced"}
    missing = set(package_modules()) - set(layers()) - faces
    assert not missing, f"modules the developer page does not place: {sorted(missing)}"


def test_no_import_runs_up_a_layer():
    layer = layers()
    mods = package_modules()
    face = {"chainode.solvers": layer["chainode.solvers.api"], "chainode.sweeps": layer["chainode.sweeps.run"],
            "chainode.reduced": layer["chainode.reduced.bca"]}
    layer.update(face)
    upward = []
    for name, path in mods.items():
        if name not in layer:
            continue
        for target in imports_of(path, name):
            if target in layer and target != name and layer[target] > layer[name]:
                upward.append(f"{name} (layer {layer[name]}) imports {target} (layer {layer[target]})")
    assert not upward, "\n".join(upward)


def test_the_files_the_page_names_exist():
    text = PAGE.read_text(encoding="utf-8")
    named = set(re.findall(r"``((?:chainode|studies|tests|docs)/[\w/]+\.(?:py|rst))``", text))
    assert len(named) >= 10
    assert not [p for p in named if not (ROOT / p).is_file()]


def test_the_public_names_are_lazy_and_listed_once_for_type_checkers():
    """``import chainode`` loads no numerical library; every public name resolves from the module the
    table names; the type checkers' imports list exactly the same names."""
    import ast
    import subprocess
    import sys

    import chainode

    probe = ("import sys, chainode; heavy = [m for m in ('numba', 'scipy', 'xarray', 'pandas', 'matplotlib') "
             "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
    for name in chainode.__all__:
        assert getattr(chainode, name) is not None, name
    assert chainode.Sweep is chainode.LambdaSweep
    import chainode.verify  # noqa: F401  (a submodule named like a public function ...)

    assert callable(chainode.verify) and chainode.verify.__name__ == "verify"   # ... leaves the function
    assert chainode.kernel.KernelParams is chainode.KernelParams          # submodules resolve too
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = chainode.no_such_name
    tree = ast.parse(Path(chainode.__file__).read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    typed = {(imp.module, a.asname or a.name) for imp in block.body for a in imp.names}
    table = {(mod, n) for mod, names in chainode._EXPORTS.items() for n in names}
    assert typed - {("similarity", "Sweep")} == table


def test_the_command_line_and_the_registry_load_no_numerical_library_and_every_method_is_found():
    """``chainode --help`` builds its parser without numba or scipy; a fresh process finds every
    method (the reduced models' too) and every contact law by name (the dissipative ones too)
    without importing the modules that define them first."""
    import subprocess
    import sys

    probe = ("import sys, chainode.cli; chainode.cli.build_parser(); "
             "print([m for m in ('numpy', 'numba', 'scipy', 'xarray') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
    probe = ("import chainode as cn; names = cn.available_methods(); "
             "s = cn.Scene(cn.Chain.uniform(6), impact_velocity=0.1, t_end=2e-5, n_out=3); "
             "print(sorted(names), cn.solve(s, method='bca').stats.method)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert "'bca'" in out and "'linear'" in out and "'dp5'" in out and out.strip().endswith("bca"), out
    probe = ("import chainode as cn; print(callable(cn.solvers.cvode.fast_path_status), "
             "callable(cn.solvers.compiled.overlap_bound))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout
    assert out.split() == ["True", "True"], out                 # submodules resolve as attributes
    probe = ("import chainode as cn; laws = [cn.Chain.uniform(4, law={'name': n}).law for n in "
             "('viscoelastic', 'hunt_crossley', 'dashpot')]; print([type(x).__name__ for x in laws])")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout
    assert out.strip() == "['ViscoelasticHertz', 'HuntCrossley', 'Dashpot']", out


def test_a_users_method_keeps_its_name_when_the_backends_load_and_a_backend_that_fails_is_named():
    """Registering a method named like one of chainode's before any lookup keeps the user's (the
    backends load on the first lookup and must not replace it); a backend that cannot be imported
    is named in the error of a lookup, not raised from deep inside the import."""
    import subprocess
    import sys

    probe = ("from chainode.solvers.registry import MethodInfo, register, get_method\n"
             "register(MethodInfo(name='RK45', backend='mine', run=lambda *a: None))\n"
             "print(get_method('rk45').backend, get_method('dp5').backend)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["mine", "compiled"], out
    probe = ("from chainode.solvers import registry\n"
             "registry.BACKENDS = registry.BACKENDS + ('chainode.no_such_backend',)\n"
             "try:\n    registry.get_method('nope')\nexcept Exception as e:\n    print(type(e).__name__, e)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.startswith("InputError method: unknown method 'nope'") and "chainode.no_such_backend could not" in out
    assert "'dp5'" in out, out
