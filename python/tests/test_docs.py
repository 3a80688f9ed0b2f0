"""The tiny examples in the docstrings run and give what they say."""

from __future__ import annotations

import doctest
import importlib.util
import os
import pathlib
import re

import pytest

import sphspline
import sphspline._errors


def test_docstring_examples():
    finder = doctest.DocTestFinder()
    tests = [t for module in (sphspline, sphspline._errors) for t in finder.find(module, module.__name__)]
    names = {t.name for t in tests if t.examples}
    # The native classes and functions document themselves in the package.
    for name in ("sphspline.SphereBSpline", "sphspline.interpolate", "sphspline.evaluate"):
        assert name in names, (name, sorted(names))
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    # Per test, not runner.summarize(), which merges tests of the same name.
    failed = attempted = 0
    for t in tests:
        r = runner.run(t)
        failed += r.failed
        attempted += r.attempted
    # Examples marked `# doctest: +SKIP` (validate's, which runs the GPU
    # check) are the only ones allowed not to run.
    examples = sum(1 for t in tests for e in t.examples if not e.options.get(doctest.SKIP))
    assert failed == 0, (failed, attempted)
    # Every other example found ran, and there are some.
    assert attempted == examples, (attempted, examples)
    assert examples >= 8, examples


ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("page", ["README.md", "docs/python.md"])
def test_front_page_examples(page, tmp_path, monkeypatch):
    """The page's Python examples run as written (each block on its own, in
    order; files they write go to a temporary folder). Without matplotlib or
    Dask, a block that needs them is skipped, except under CI, where .ci/run
    installs both and a missing one fails."""
    text = (ROOT / page).read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert blocks, f"{page} has Python examples"
    monkeypatch.chdir(tmp_path)
    for i, block in enumerate(blocks):
        needs = {m for m in ("dask", "distributed") if re.search(rf"^\s*(import|from) {m}\b", block, re.M)}
        if ".plot(" in block:
            needs.add("matplotlib")
        for module in sorted(needs):
            if importlib.util.find_spec(module) is None:
                if os.environ.get("CI", "").strip():
                    pytest.fail(f"{page} block {i}: {module} is missing under CI")
                pytest.skip(f"{page} block {i} needs {module}")
        if "matplotlib" in needs:
            import matplotlib

            matplotlib.use("Agg")
        # As a script runs it (the Dask example starts its worker processes
        # under `if __name__ == "__main__":`).
        exec(compile(block, f"{page} (Python block {i})", "exec"), {"__name__": "__main__"})
