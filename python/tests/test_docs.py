"""The tiny examples in the docstrings run and give what they say."""

from __future__ import annotations

import doctest

import sphspline
import sphspline._errors


def test_docstring_examples():
    for module in (sphspline, sphspline._errors):
        finder = doctest.DocTestFinder()
        tests = [t for obj in (module,) for t in finder.find(obj, module.__name__)]
        # The native class documents itself in the same package.
        tests += finder.find(sphspline.SphereBSpline, "sphspline.SphereBSpline")
        runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
        for t in tests:
            runner.run(t)
        result = runner.summarize(verbose=False)
        assert result.failed == 0
    assert result.attempted > 0 or module is sphspline._errors
    n = sum(len(t.examples) for t in doctest.DocTestFinder().find(sphspline, "sphspline"))
    assert n >= 8, n
