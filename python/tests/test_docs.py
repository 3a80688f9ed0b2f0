"""The tiny examples in the docstrings run and give what they say."""

from __future__ import annotations

import doctest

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
