"""Sphinx configuration of sdql's API reference (built in CI with warnings as errors).

Build: ``python -m sphinx -W --keep-going -b html docs/api docs/api/_build``.
"""

from sdql import __version__

project = "sdql"
author = "the sdql developers"
release = version = __version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode"]
# numpydoc-style docstrings, read by napoleon (part of Sphinx: no extra package).
napoleon_google_docstring = False
napoleon_numpy_docstring = True
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# Gymnasium's own docstrings (Env.step, ...) are not numpydoc: document only ours.
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False
