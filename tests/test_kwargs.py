"""Meta-test in the style of python-control's ``kwargs_test.py``: every public callable rejects an
unknown keyword argument with the library's own error, which lists the keywords it takes.

The callables are collected from the ``__all__`` lists (so a new public name is tested without
being added here) plus the public constructors and methods named in ``METHODS``. Each is called
with the bogus keyword alone: the check must come before argument binding, or a missing positional
argument would be reported (as a bare ``TypeError``) instead of the unknown option.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import pytest

import pdpso
from pdpso import model, optimizers, paper, plots, sim, tuning, viz
from pdpso.checks import strict_keywords
from pdpso.exceptions import PdpsoError, UnknownOptionError
from pdpso.viz import scene

BOGUS = "not_an_option"
# the public functions of pdpso.viz (its __all__ also holds CAMERAS and the server class)
VIZ_FUNCTIONS = ("animate_cli", "arm_for_result", "export_html", "show")
# public constructors and methods of public classes: (class, method name)
METHODS = (
    (pdpso.Arm, "from_urdf"),
    (pdpso.Arm, "from_robot_data"),
    (pdpso.Arm, "from_description"),
    (pdpso.Arm, "perturbed"),
    (pdpso.Arm, "with_locked"),
    (pdpso.tuning.ZieglerNicholsResult, "from_ultimate"),
    (pdpso.Experiment, "replace"),
)
# known failures, each to be fixed in its own file; strict: a fixed one must leave this list
LEAD = "documented by the lead"
XFAIL: set[str] = set()


def _is_api(obj: Any) -> bool:
    """A function or a class, but not an exception class or a protocol (which is not called)."""
    if isinstance(obj, type):
        return not issubclass(obj, BaseException) and not getattr(obj, "_is_protocol", False)
    return inspect.isfunction(obj)


def public_callables() -> dict[str, tuple[Any, str | None]]:
    """Dotted name -> (the function or class, None) or (the class, method name)."""
    found: dict[str, tuple[Any, str | None]] = {}
    for module, prefix, names in (
        (pdpso, "pdpso", pdpso.__all__),
        (model, "pdpso.model", model.__all__),
        (sim, "pdpso.sim", sim.__all__),
        (tuning, "pdpso.tuning", tuning.__all__),
        (optimizers, "pdpso.optimizers", optimizers.__all__),
        (paper, "pdpso.paper", paper.__all__),
        (viz, "pdpso.viz", VIZ_FUNCTIONS),
        (plots, "pdpso.plots", plots.__all__),
    ):
        for name in names:
            obj = getattr(module, name)
            # a top-level name is tested once, under the name users call it by
            if _is_api(obj) and all(obj is not seen for seen, _ in found.values()):
                found[f"{prefix}.{name}"] = (obj, None)
    for cls, method in METHODS:
        found[f"pdpso.{cls.__name__}.{method}"] = (cls, method)
    return found


CALLABLES = public_callables()


def cases() -> list[Any]:
    marks = {name: pytest.mark.xfail(strict=True, reason=LEAD) for name in XFAIL}
    return [pytest.param(name, id=name, marks=marks.get(name, ())) for name in sorted(CALLABLES)]


@pytest.fixture(scope="module")
def instances(arm: pdpso.Arm) -> dict[type, Any]:
    """One object of each class whose instance methods are tested."""
    return {pdpso.Arm: arm, pdpso.Experiment: pdpso.Experiment(arm=arm)}


def resolve(name: str, instances: dict[type, Any]) -> Callable[..., Any]:
    """What a user calls: the function or class, a classmethod, or an instance's bound method."""
    obj, method = CALLABLES[name]
    if method is None:
        if inspect.isabstract(obj):
            # Python refuses an abstract class before __init__ runs; its __init__ (inherited
            # by the concrete subclasses, which are tested themselves) must still check.
            return lambda **kwargs: obj.__init__(None, **kwargs)
        return obj
    if isinstance(inspect.getattr_static(obj, method), classmethod | staticmethod):
        return getattr(obj, method)
    return getattr(instances[obj], method)


def keywords(fn: Callable[..., Any]) -> tuple[set[str], bool]:
    """The names ``fn`` takes as keywords (self and cls excluded), and whether it has **kwargs."""
    params = list(inspect.signature(fn).parameters.values())
    if params and params[0].name in ("self", "cls"):
        params = params[1:]
    named = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return named, any(p.kind is p.VAR_KEYWORD for p in params)


def test_the_list_is_not_empty():
    """A broken collection would make every parametrised test vanish silently."""
    assert len(CALLABLES) > 50
    for name in ("pdpso.ComputedTorque", "pdpso.viz.show", "pdpso.plots.tracking"):
        assert name in CALLABLES
    assert "pdpso.ConfigError" not in CALLABLES and "pdpso.model.ROBOTS" not in CALLABLES


@pytest.mark.parametrize("name", cases())
def test_unknown_keyword_is_refused(name: str, instances: dict[type, Any]):
    fn = resolve(name, instances)
    with pytest.raises(UnknownOptionError) as info:
        fn(**{BOGUS: 1})
    err = info.value
    assert isinstance(err, PdpsoError) and isinstance(err, TypeError)
    assert isinstance(err, KeyError)
    assert err.name == BOGUS
    obj, method = CALLABLES[name]
    named, var_keyword = keywords(getattr(obj, method) if method else obj)
    known = set(err.known)
    assert not {"self", "cls"} & known
    if var_keyword:
        assert named <= known  # plus the options its **kwargs accepts
    else:
        assert known == named
    message = str(err)
    assert BOGUS in message and obj.__name__ in message
    for keyword in err.known:
        assert repr(keyword) in message


# ---------------------------------------------------------------------------- the mechanism
def test_options_of_show_and_animate_cli_are_those_of_export_html():
    """``show(**options)`` and ``animate_cli(**options)`` forward scene options: the names they
    accept are export_html's keyword-only parameters, nothing more, nothing less."""
    params = inspect.signature(viz.export_html).parameters.values()
    scene_options = {p.name for p in params if p.kind is p.KEYWORD_ONLY}
    assert set(scene.SCENE_OPTIONS) == scene_options
    for fn in (viz.show, viz.animate_cli):
        with pytest.raises(UnknownOptionError) as info:
            fn("no result", **{BOGUS: 1})  # checked before the arguments are looked at
        named, _ = keywords(fn)
        assert set(info.value.known) == named | scene_options


def test_scene_option_reaches_show(arm: pdpso.Arm):
    """A real scene option passes the check (and is then validated by the scene)."""
    res = pdpso.simulate(
        pdpso.Experiment(arm=arm, t_final=0.01, dt=0.005), pdpso.ComputedTorque(kp=100.0, kd=20.0)
    )
    with pytest.raises(pdpso.ConfigError, match="fps"):
        viz.show(arm, res, fps=-1.0)


def test_decorator_on_methods_and_classmethods():
    class Thing:
        @strict_keywords
        def __init__(self, a: int, *, b: int = 0) -> None:
            self.a, self.b = a, b

        @classmethod
        @strict_keywords
        def make(cls, a: int) -> Thing:
            return cls(a)

        @strict_keywords
        def scaled(self, factor: int = 2) -> int:
            return self.a * factor

    assert Thing.make(a=3).scaled(factor=3) == 9
    for call, known in (
        (lambda: Thing.make(c=1), ("a",)),
        (lambda: Thing(1).scaled(c=1), ("factor",)),
        (lambda: Thing(c=1), ("a", "b")),
    ):
        with pytest.raises(UnknownOptionError) as info:
            call()
        assert tuple(info.value.known) == known
    with pytest.raises(TypeError, match="below @classmethod"):
        strict_keywords(classmethod(lambda cls: cls))


def test_decorator_with_options():
    @strict_keywords(options=("fps", "item"))
    def show(result, **options):
        return result, options

    assert show(1, fps=2) == (1, {"fps": 2})
    with pytest.raises(UnknownOptionError) as info:
        show(1, colour="red")
    assert info.value.known == ["result", "fps", "item"]
    assert "'fps'" in str(info.value) and "show()" in str(info.value)


def test_decorated_class_keeps_its_signature_and_docstring():
    sig = inspect.signature(pdpso.sim.Step)
    assert list(sig.parameters) == ["final", "initial"]
    assert inspect.signature(pdpso.Arm.from_urdf).parameters["path"].name == "path"
    assert "Load an arm from a URDF file" in (pdpso.Arm.from_urdf.__doc__ or "")
    assert pdpso.PSOConfig(n_particles=3).n_particles == 3  # a frozen dataclass still builds


@pytest.mark.parametrize(
    "fn",
    [
        pdpso.Arm.rnea_into,
        pdpso.Arm.aba_into,
        pdpso.sim.Step.__call__,
        pdpso.sim.Sine.__call__,
        pdpso.sim.Quintic.__call__,
        pdpso.sim.Waypoints.__call__,
        pdpso.sim.FunctionReference.__call__,
        pdpso.sim.SineDisturbance.__call__,
        pdpso.sim.Friction.__call__,
        pdpso.sim.Loads.__call__,
        pdpso.tuning.Cost.partial,
    ],
    ids=lambda fn: fn.__qualname__,
)
def test_hot_path_is_not_wrapped(fn):
    """What the integrator calls at every stage stays a plain function (no per-call check)."""
    assert not hasattr(fn, "__wrapped__")


def test_bound_controller_is_not_wrapped(arm: pdpso.Arm):
    bound = pdpso.ComputedTorque(kp=1.0, kd=1.0).bind(arm)
    for name in ("torque", "raw_torque", "feedback"):
        assert not hasattr(getattr(type(bound), name), "__wrapped__")
