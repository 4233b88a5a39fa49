"""Pages generated at build time, so that nothing is written twice.

* ``guide/``: not generated. The pages are written in ``docs/guide/``; as
  Sphinx reads them, their code names are linked to the API pages
  (``linpred_guide.py``).
* ``notebooks/``: the notebooks of the repository's ``notebooks/`` (or of the
  directory that the ``linpred_notebooks`` setting names: the test suite's
  executed copies), which myst-nb executes or shows. They are placed inside
  the source tree rather than linked: Sphinx resolves symbolic links, and a
  linked notebook's relative links to its neighbours would then point outside
  the documentation.
* ``api/generated/``: one page per layer of the package, listing every
  public name (``__all__`` of ``linpred`` and of the public modules listed in
  it) by the module that defines it. A name added to ``__all__`` appears
  without an edit here; a name whose module matches no layer lands on
  "Other", so nothing public is ever left out.

Files are rewritten only when their text changes, so incremental builds stay
incremental. The two generated directories are build products (see ``docs/.gitignore``).
"""

import inspect
from pathlib import Path

from linpred._public import public_objects
from linpred_guide import code_targets, link_code

# (file stem, title, module prefixes, introduction). Order: the page order; first match wins.
LAYERS = [
    ("01-system-design", "System and design", ("linpred.linear.system", "linpred.design"),
     "The plant :math:`X'(t) = A X(t) + \\sum_i b_i U_i(t - D_i)` and delay-free gain design in "
     "``u = K x``."),
    ("02-sampled", "Sampled data: controllers, simulation, results, history", ("linpred.loop", "linpred.linear"),
     "The predictor and nominal controllers, the exact zero-order-hold simulation, its result, and "
     "the buffer of held inputs the controllers read."),
    ("03-sweep", "Sweeps", ("linpred.sweeps", "linpred.sweep", "linpred.batch"),
     "Many runs or analyses over a grid of parameters."),
    ("04-analysis", "Analysis", ("linpred.analysis", "linpred.exact"),
     "Characteristic roots and delay margins of the uncompensated loop, measured and certified decay, "
     "and the side-by-side comparison."),
    ("05-nonlinear", "Nonlinear plants", ("linpred.nonlinear",), None),
    ("06-examples", "Worked examples", ("linpred.examples",), None),
    ("07-plot", "Plots", ("linpred.plot",), None),
    ("08-errors", "Errors, warnings and BLAS threads", ("linpred.errors", "linpred.blas"), None),
]
OTHER = ("99-other", "Other", (), "Public names whose module belongs to none of the layers above.")


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    data = text.encode("utf-8") if isinstance(text, str) else text
    if not path.exists() or path.read_bytes() != data:
        path.write_bytes(data)


def _remove_stale(directory, pattern, wanted):
    for stale in directory.glob(pattern):
        if stale.name not in wanted:
            stale.unlink()


def place_notebooks(srcdir, notebooks):
    wanted = set()
    for notebook in sorted(notebooks.glob("*.ipynb")):
        _write(srcdir / "notebooks" / notebook.name, notebook.read_bytes())
        wanted.add(notebook.name)
    _remove_stale(srcdir / "notebooks", "*.ipynb", wanted)


def _layer(obj):
    module = getattr(obj, "__module__", "") or ""
    for layer in LAYERS:
        if any(module == prefix or module.startswith(prefix + ".") for prefix in layer[2]):
            return layer
    return OTHER


def _foreign_bases(cls):
    """Names of the bases of `cls` defined outside linpred (``object``, ``Sequence``...): their members are not ours."""
    return sorted({base.__name__ for base in cls.__mro__[1:] if not base.__module__.startswith("linpred")})


def _directive(path, obj):
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return f".. autoexception:: {path}\n"
    if inspect.isclass(obj):
        return f".. autoclass:: {path}\n   :members:\n   :inherited-members: {', '.join(_foreign_bases(obj))}\n"
    return f".. autofunction:: {path}\n"


def generate_api(srcdir):
    pages = {}
    for path, obj in public_objects():
        pages.setdefault(_layer(obj), []).append((path, obj))
    wanted = set()
    for layer in LAYERS + [OTHER]:
        entries = pages.get(layer)
        if not entries:
            continue
        stem, title, prefixes, intro = layer
        if intro is None:  # a public module: its own docstring introduces the page (and :mod: links land here)
            intro = f".. automodule:: {prefixes[0]}\n   :no-members:"
        else:  # names in the entries' summaries resolve as from the package (``:func:`sweep```)
            intro = f".. currentmodule:: linpred\n\n{intro}"
        # Below an automodule or currentmodule, autosummary wants names relative to that module.
        module = prefixes[0] + "." if layer[3] is None else "linpred."
        rows = "\n".join(f"   {path.removeprefix(module)}" if module and path.startswith(module) else f"   ~{path}"
                         for path, _ in entries)
        body = "\n".join(_directive(path, obj) for path, obj in entries)
        text = (f".. Generated by docs/_ext/linpred_pages.py from __all__: do not edit.\n\n"
                f"{title}\n{'=' * len(title)}\n\n{intro}\n\n"
                f".. autosummary::\n   :nosignatures:\n\n{rows}\n\n{body}")
        _write(srcdir / "api" / "generated" / f"{stem}.rst", text)
        wanted.add(f"{stem}.rst")
    _remove_stale(srcdir / "api" / "generated", "*.rst", wanted)


def _generate(app):
    srcdir = Path(app.srcdir)
    place_notebooks(srcdir, Path(app.config.linpred_notebooks or srcdir.parent / "notebooks"))
    generate_api(srcdir)


def _link_guide(app, docname, source):
    """A guide page's code names as links to their API entries (the page's file is left as written)."""
    if docname.startswith("guide/"):
        source[0] = link_code(source[0], code_targets())


def setup(app):
    app.add_config_value("linpred_notebooks", None, "env")
    app.connect("builder-inited", _generate)
    app.connect("source-read", _link_guide)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
