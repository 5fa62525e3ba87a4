"""Every parameter of every public function is documented (numpydoc ``Parameters`` section)."""

import inspect
import re

import pytest

import trustuav

PUBLIC = [getattr(trustuav, name) for name in trustuav.__all__ if inspect.isfunction(getattr(trustuav, name))]


def _documented(doc: str) -> set[str]:
    """Names in the numpydoc Parameters section of a docstring (as ``inspect.getdoc`` gives it)."""
    m = re.search(r"^Parameters\n-+\n(.*?)(?=^\w[\w ]*\n-+\n|\Z)", doc, re.S | re.M)
    if not m:
        return set()
    names = set()
    for line in m.group(1).splitlines():
        hit = re.match(r"^([A-Za-z_][\w, ]*?)\s*(:.*)?$", line)
        if hit:
            names |= {n.strip() for n in hit.group(1).split(",")}
    return names


@pytest.mark.parametrize("fn", PUBLIC, ids=lambda f: f.__name__)
def test_public_function_documents_every_parameter(fn):
    params = [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]
    if not params:
        return
    doc = inspect.getdoc(fn) or ""
    missing = [p for p in params if p not in _documented(doc)]
    assert not missing, f"{fn.__module__}.{fn.__name__}: undocumented parameters {missing}"


def test_the_check_finds_a_missing_parameter():
    def f(a, b):
        """Do it.

        Parameters
        ----------
        a : int
        """

    assert _documented(inspect.getdoc(f)) == {"a"}
