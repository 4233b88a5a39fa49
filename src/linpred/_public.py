"""The public API as a list: what the docstring test checks and the documentation site lists."""

import importlib
import inspect
import types

#: Modules whose ``__all__`` is the public API (submodules listed there with an ``__all__`` of their own join it).
PUBLIC_MODULES = ("linpred", "linpred.nonlinear", "linpred.plot")


def public_objects():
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
