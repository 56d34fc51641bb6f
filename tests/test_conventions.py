"""Packaging conventions: typed (PEP 561), annotated public callables, project links."""

import inspect
import tomllib
from importlib import metadata
from pathlib import Path

import chainode as cn

ROOT = Path(__file__).resolve().parent.parent


def _public_callables():
    """(name, function) for every exported function and every public method/property of an exported class."""
    for name in cn.__all__:
        obj = getattr(cn, name)
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue
            for member, value in vars(obj).items():
                if member.startswith("_"):
                    continue
                if isinstance(value, (classmethod, staticmethod)):
                    value = value.__func__
                elif isinstance(value, property):
                    value = value.fget
                if inspect.isfunction(value):
                    yield f"{name}.{member}", value
        elif inspect.isfunction(obj):
            yield name, obj


def _unannotated(fn):
    sig = inspect.signature(fn)
    bad = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls") and p.annotation is p.empty]
    if sig.return_annotation is sig.empty:
        bad.append("return")
    return bad


def test_every_public_callable_is_annotated():
    found = dict(_public_callables())
    assert {"solve", "Chain.container", "Trajectory.arrival_time", "UnitSystem.to_si"} <= set(found)
    missing = {name: bad for name, fn in found.items() if (bad := _unannotated(fn))}
    assert not missing, f"public callables without annotations (parameters or return): {missing}"


def test_unannotated_detector_fires():
    def f(a, b: int):
        return a

    assert _unannotated(f) == ["a", "return"]


def test_package_is_typed_and_ships_the_marker():
    assert (Path(cn.__file__).parent / "py.typed").is_file()
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "py.typed" in conf["tool"]["setuptools"]["package-data"]["chainode"]


def test_project_urls_in_metadata():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    urls = conf["project"]["urls"]
    assert {"Documentation", "Source", "Issues"} <= set(urls)
    assert all(u.startswith("https://") for u in urls.values())
    installed = metadata.metadata("chainode").get_all("Project-URL") or []
    assert any(u.startswith("Source") for u in installed), installed


def test_trajectory_status_and_message_beside_success():
    scene = cn.Scene(cn.Chain.uniform(4), impact_velocity=0.1, t_end=2e-5, n_out=5)
    ok = cn.solve(scene, method="dp5", rtol=1e-6)
    assert (ok.success, ok.status) == (True, 0) and ok.message == ok.stats.message
    bad = cn.solve(scene, method="dp5", atol=1e-300, raise_on_failure=False)   # step size underflow
    assert not bad.success and bad.status < 0 and bad.status == bad.stats.status
    assert bad.message.startswith("step size underflow")
