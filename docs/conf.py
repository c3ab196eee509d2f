"""Sphinx configuration for the qftopt documentation.

Build (from the repository root)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: autodoc imports and the gallery never open windows

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # document the working tree, also without `pip install -e .`

import qftopt  # noqa: E402

# -- Project -----------------------------------------------------------------------------
project = "qftopt"
author = "qftopt contributors"
copyright = "qftopt contributors"
release = qftopt.__version__
version = ".".join(release.split(".")[:2])

# -- General -----------------------------------------------------------------------------
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx.ext.intersphinx",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "matplotlib.sphinxext.plot_directive",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
default_role = "literal"  # `x` in a docstring is code, not an unresolved reference

# -- autodoc / autosummary -----------------------------------------------------------------
autosummary_generate = True
autosummary_generate_overwrite = True
autosummary_imported_members = False
autosummary_ignore_module_all = False   # a module page lists its __all__ (qftopt.fjr re-exports)
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"          # numpydoc "Parameters" sections carry the types
autodoc_inherit_docstrings = True

# -- numpydoc ------------------------------------------------------------------------------
numpydoc_show_class_members = False    # the autosummary class template lists the members
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- MyST (the markdown pages under docs/ are included unchanged) --------------------------
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

# -- intersphinx ---------------------------------------------------------------------------
# Off by default so that the build needs no network; QFTOPT_DOCS_INTERSPHINX=1 enables it.
intersphinx_mapping: dict[str, tuple[str, None]] = {}
if os.environ.get("QFTOPT_DOCS_INTERSPHINX"):
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable/", None),
        "matplotlib": ("https://matplotlib.org/stable/", None),
        "control": ("https://python-control.readthedocs.io/en/latest/", None),
    }

# -- sphinx-gallery ------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "remove_config_comments": True,
    "download_all_examples": False,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
}

# -- matplotlib plot directive (figures drawn during the build by docs/figures/*.py) --------
# Each script runs in the Sphinx process with docs/figures on sys.path; docs/figures/_figdata.py
# caches what several figures share (computed by qftopt, or read from benchmarks/results/*.json).
plot_formats = [("png", 110)]
plot_html_show_formats = False
plot_html_show_source_link = True      # every figure links to the script that drew it
plot_include_source = False
plot_rcparams = {"savefig.bbox": "tight"}
plot_apply_rcparams = True

# -- HTML ----------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"qftopt {release}"
html_static_path = ["_static"]
html_css_files = ["qftopt.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"index": [], "api": [], "auto_examples/index": []}
