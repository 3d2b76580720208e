"""Sphinx configuration: API reference from the numpydoc docstrings, the user guide in
Markdown (MyST), and a gallery of examples that run at every build (sphinx-gallery).

``make docs`` builds it with warnings as errors; ``tests/test_docs.py`` does too.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import taylorid

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "taylorid"
author = "taylorid developers"
copyright = "2026, taylorid developers"
release = taylorid.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
templates_path = ["_templates"]  # the class page lists each public method, one page each
exclude_patterns = ["_build", "model-format.md", "auto_examples/*.ipynb", "auto_examples/*.py"]
myst_heading_anchors = 3
autosummary_generate = True
autodoc_typehints = "none"  # the numpydoc Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
default_role = "py:obj"
suppress_warnings = ["myst.xref_missing"]  # README-style links to files outside the docs

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
}

# The real-data page's figures need the benchmark data: with TAYLORID_DATA set (a folder
# holding silverbox/, emps/, bouc_wen/, daisy_robot_arm/), the build remakes them (about
# 8 minutes); otherwise the committed images of the last run stay.
if os.environ.get("TAYLORID_DATA"):
    from taylorid.studies.benchmarks import run_benchmark

    _data = Path(os.environ["TAYLORID_DATA"])
    for _name in ("silverbox", "emps", "bouc_wen", "daisy_robot_arm"):
        if (_data / _name).is_dir():
            run_benchmark(_name, _data / _name, out=Path(__file__).parent / "figures")

html_theme = "furo"  # what scientific-Python users know (pip, attrs, urllib3 use it)
html_title = f"taylorid {release}"
html_static_path: list[str] = []
