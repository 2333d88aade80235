"""Sphinx configuration of the fractalcrush documentation (built by ``bash docs/build``).

How these pages are built, and why so: with Sphinx, the pydata-sphinx-theme and numpydoc, as
the pages of numpy, scipy and polars' Python API are, with myst-parser and myst-nb for Markdown
and executed pages (as scipy's and numpy's tutorials use):

- The API reference comes from the *installed* package: autodoc imports ``fractalcrush`` as a
  user would, so the compiled module ``fractalcrush._core`` (a Rust extension with no Python
  source to parse) is documented from what it really exports.
- The docstrings are already numpydoc's (``Parameters``, ``Returns``, ``Raises``, ``Examples``).
- The pages a user runs are executed: myst-parser reads the measurement pages (``model.md``,
  ``accuracy.md``, ...) where they have always been, so links into them from the repository keep
  working, and myst-nb executes the tutorial as a notebook on every build.
- The equations are rendered by MathJax from a local copy (sphinx-mathjax-offline): the site
  needs no network, and tests/test_docs_site.py checks that it loads none.

``bash docs/build`` builds them into ``docs/_build/html`` with warnings as errors and nitpicky
references, so a broken internal link fails the build; ``tests/run`` runs it, and
``tests/test_examples.py`` runs every code block of these pages and of the README.
"""

import fractalcrush

project = "fractalcrush"
author = "the fractalcrush authors"
copyright = "the fractalcrush authors; MIT licence"  # noqa: A001 (Sphinx's name)
release = fractalcrush.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_nb",
    # MathJax from the package's own copy, copied into _static: the equations render with no
    # network (a reader offline, a site behind a firewall), where Sphinx's default loads
    # MathJax from a CDN.
    "sphinx-mathjax-offline",
]

# Sources: every .md under docs/ is a page; the existing measurement pages (model.md, ...) stay
# where they were so that links into them from the repository keep working.
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
root_doc = "index"

# -- warnings: broken internal references fail the build (-n -W in docs/build) ---------------
nitpicky = True
# Types of other packages: no network at build time, so no intersphinx inventories; their
# names are shown as written rather than linked.
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(np|numpy|npt|pd|pandas|pa|pyarrow|matplotlib|mpl|os|pathlib|typing|collections"
        r"|concurrent|dask|distributed|threading|meshio|h5py)(\..*)?",
    ),
    (
        r"py:.*",
        r"(Any|Axes|Figure|Path|Sequence|Iterable|Iterator|Mapping|Callable|NamedTuple"
        r"|ndarray|DataFrame|Executor|Client|PathLike|optional|callable)",
    ),
]

# -- autodoc and numpydoc ------------------------------------------------------------------------
autodoc_member_order = "bysource"
# The summary tables of the API pages (docs/api/*.rst) are written by hand, grouped by theme;
# autosummary makes no stub pages of its own.
autosummary_generate = False
# A page's table of contents (the right-hand sidebar) lists its sections, not every documented
# member: Sample alone has some ninety, which the summary tables group by theme instead.
toc_object_entries = False
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -- MyST and myst-nb ----------------------------------------------------------------------------
# dollarmath and amsmath: the model's equations as LaTeX ($...$, $$...$$), rendered by MathJax.
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath", "amsmath"]
myst_heading_anchors = 3
# The tutorial runs on every build, and a failing cell fails the build.
nb_execution_mode = "force"
nb_execution_timeout = 300
# Each notebook runs in a fresh temporary folder, so it writes nothing into docs/.
nb_execution_in_temp = True
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# -- HTML ----------------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"fractalcrush {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "secondary_sidebar_items": ["page-toc"],
}
# Pages without sub-pages need no section navigation: the article takes the width.
html_sidebars = {
    page: []
    for page in ("index", "getting-started", "tutorial", "guide", "outputs", "model", "paper")
    + ("accuracy", "scenes", "studies", "performance")
}
html_static_path: list[str] = []


# -- `name` in a docstring -----------------------------------------------------------------------
# The docstrings name objects in single backticks (numpy's habit). As on numpy's pages, such a
# name becomes a link when it names a documented object (`Sample.compress`, `History`) and stays
# emphasised text when it does not (a parameter, `leaves`, a module constant): not every name in
# backticks is an object, so such a name is no broken reference. (autosummary's "autolink" role
# decides by importing the name, and then warns for an importable name that has no page.)
default_role = "obj_or_text"


def _obj_or_text(name, rawtext, text, lineno, inliner, options=None, content=None):
    from docutils import nodes
    from sphinx.addnodes import pending_xref

    env = inliner.document.settings.env
    node = pending_xref(rawtext, refdomain="py", reftype="obj", reftarget=text, obj_or_text=True)
    node["py:module"] = env.ref_context.get("py:module")
    node["py:class"] = env.ref_context.get("py:class")
    node += nodes.literal(rawtext, text, classes=["xref", "py", "py-obj"])
    return [node], []


def _unresolved_as_text(app, env, node, contnode):
    from docutils import nodes

    if node.get("obj_or_text"):
        return nodes.emphasis(node.astext(), node.astext())
    return None


def setup(app):
    app.add_role("obj_or_text", _obj_or_text)
    app.connect("missing-reference", _unresolved_as_text)
