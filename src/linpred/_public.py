"""The public API as a list: what the docstring and typing tests check and the documentation site lists."""

import importlib
import inspect
import types
from collections.abc import Callable, Iterator
from typing import Any

#: Modules whose ``__all__`` is the public API (submodules listed there with an ``__all__`` of their own join it).
PUBLIC_MODULES = ("linpred", "linpred.nonlinear", "linpred.plot")


def public_objects() -> list[tuple[str, Any]]:
    """``(public path, object)`` of every public function and class, in ``__all__`` order, each once.

    Returns
    -------
    list of (str, object)
    """
    seen, found = set(), []
    modules = [importlib.import_module(name) for name in PUBLIC_MODULES]
    while modules:
        module = modules.pop(0)
        for name in module.__all__:
            obj = getattr(module, name)
            if isinstance(obj, types.ModuleType):
                if hasattr(obj, "__all__") and obj.__name__ not in PUBLIC_MODULES:
                    modules.append(obj)
                continue
            if id(obj) not in seen and (inspect.isfunction(obj) or inspect.isclass(obj)):
                seen.add(id(obj))
                found.append((f"{module.__name__}.{name}", obj))
    return found


def is_linpred(obj: object) -> bool:
    """Whether `obj` is defined in linpred (by its ``__module__``)."""
    module = getattr(obj, "__module__", None) or ""
    return module == "linpred" or module.startswith("linpred.")


def public_members(cls: type) -> Iterator[tuple[str, str, Callable[..., Any]]]:
    """``(name, kind, function)`` for the public methods and properties of `cls` defined in linpred.

    `kind` is ``"property"`` (the function is the getter), ``"staticmethod"``
    or ``"method"`` (class methods included). Members inherited from a
    linpred base class are included, those inherited from outside linpred
    (``object``, ``ValueError``, ``Protocol``) are not.

    Parameters
    ----------
    cls : type
        A public class.

    Yields
    ------
    (str, str, function)
    """
    members = {}
    for base in reversed(cls.__mro__):
        if not is_linpred(base):
            continue
        for name, attr in vars(base).items():
            if not name.startswith("_"):
                members[name] = attr
    for name, attr in sorted(members.items()):
        if isinstance(attr, property) and attr.fget is not None:
            yield name, "property", attr.fget
        elif isinstance(attr, staticmethod):
            yield name, "staticmethod", attr.__func__
        elif isinstance(attr, classmethod):
            yield name, "method", attr.__func__
        elif inspect.isfunction(attr):
            yield name, "method", attr


def public_targets() -> Iterator[tuple[str, str, Any, type | None]]:
    """``(public path, kind, object, owner class or None)`` of every public function, class, method and property.

    `kind` is ``"function"``, ``"class"``, or a kind of :func:`public_members`
    (then the owner is the public class). A method inherited by several
    public classes is given once, under the first of them.

    Yields
    ------
    (str, str, object, type or None)
    """
    seen = set()
    for qualname, obj in public_objects():
        if inspect.isclass(obj):
            yield qualname, "class", obj, None
            for name, kind, func in public_members(obj):
                if (name, id(func)) not in seen:
                    seen.add((name, id(func)))
                    yield f"{qualname}.{name}", kind, func, obj
        else:
            yield qualname, "function", obj, None
