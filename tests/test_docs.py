"""The documentation site builds with warnings as errors: a broken reference, a bad
docstring section or a failing gallery example fails the tests (and CI)."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPHINX = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]


def test_docs_build_with_warnings_as_errors(tmp_path):
    # Build from a copy: sphinx-gallery and autosummary write into the source folder.
    shutil.copytree(ROOT / "docs", tmp_path / "docs", ignore=shutil.ignore_patterns("_build"))
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    out = tmp_path / "html"
    proc = subprocess.run(
        [*SPHINX, str(tmp_path / "docs"), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    api = (out / "generated" / "taylorid.TaylorModel.html").read_text(encoding="utf-8")
    assert "Parameters" in api and "degrees" in api  # numpydoc rendered the docstring
    gallery = (out / "auto_examples" / "plot_d_optimal.html").read_text(encoding="utf-8")
    assert "log10|det A|" in gallery  # the example ran and its output is on the page
    for page in (
        "getting-started",
        "paper",
        "noisy-logs",
        "input-output",
        "scale",
        "cli",
        "model-files",
    ):
        assert (out / "guide" / f"{page}.html").exists(), page


def test_the_input_output_guides_refinement_example_runs():
    """The guide's code block on refining a given system runs as written and says what it
    refined."""
    import contextlib
    import io
    import re
    from pathlib import Path

    guide = (Path(__file__).parents[1] / "docs" / "guide" / "input-output.md").read_text()
    section = guide.split("## Refining a system you give", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "input-output.md", "exec"), {})
    assert out.getvalue().strip() == "the given state-space system"


def test_the_getting_started_page_runs_and_prints_what_it_says(tmp_path, monkeypatch):
    """Every Python block of the getting-started page, in order, in one namespace; each
    block followed by a text block prints exactly that text."""
    import contextlib
    import io
    import re

    page = (ROOT / "docs" / "guide" / "getting-started.md").read_text()
    blocks = re.findall(r"```(python|text)\n(.*?)```", page, flags=re.S)
    monkeypatch.chdir(tmp_path)  # the page writes report.html, motor.json and motor.h
    namespace: dict = {}
    checked = 0
    for i, (kind, body) in enumerate(blocks):
        if kind != "python":
            continue
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(body, f"getting-started.md block {i}", "exec"), namespace)
        if i + 1 < len(blocks) and blocks[i + 1][0] == "text":
            assert out.getvalue() == blocks[i + 1][1], (i, out.getvalue())
            checked += 1
    assert checked == 5
    for name in ("report.html", "motor.json", "motor.h"):
        assert (tmp_path / name).stat().st_size > 1000, name


def test_every_code_block_of_the_input_output_guide_runs(tmp_path, monkeypatch):
    """The guide's Python blocks, in order, in one namespace, each printing what its
    comments say (the checks are the prints' own comparisons: True where it says so)."""
    import contextlib
    import io
    import re
    import warnings

    guide = (ROOT / "docs" / "guide" / "input-output.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", guide, flags=re.S)
    assert len(blocks) >= 7
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i, code in enumerate(blocks):
            exec(compile(code, f"input-output.md block {i}", "exec"), namespace)
    printed = out.getvalue()
    assert "False" not in printed, printed
    assert printed.count("True") >= 4, printed
    assert (tmp_path / "io-report.html").stat().st_size > 10_000


def test_the_readme_quick_starts_print_what_the_readme_says(tmp_path, monkeypatch):
    """Both quick starts of the README run as written and print exactly the lines shown
    under them."""
    import contextlib
    import io
    import re
    import warnings

    readme = (ROOT / "README.md").read_text()
    pairs = re.findall(r"```python\n(.*?)```\n\nprints\n\n```\n(.*?)```", readme, flags=re.S)
    assert len(pairs) == 2
    monkeypatch.chdir(tmp_path)  # the first writes report.html, taylorid_model.h, io.json
    for i, (code, shown) in enumerate(pairs):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)  # the README shows today's API
            exec(compile(code, f"README quick start {i}", "exec"), {})
        assert out.getvalue() == shown, (i, out.getvalue())
