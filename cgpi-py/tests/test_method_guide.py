"""The package carries the method guide (issue 21): ``cgpi.method_guide()``
is ``cgpi/METHOD.md`` of the installed package, and it is the repository's
``docs/METHOD.md`` byte for byte, so every ``docs/METHOD.md §N`` in the
docstrings resolves in a wheel installed without the repository (the
repository's citation test, ``tests/tests/citations.rs``, checks that each
cited section exists)."""

from pathlib import Path

import cgpi

REPO_GUIDE = Path(__file__).resolve().parents[2] / "docs" / "METHOD.md"


def test_the_package_carries_the_repository_guide():
    guide = cgpi.method_guide()
    assert guide.parent == Path(cgpi.__file__).resolve().parent
    assert guide.is_file(), guide
    assert guide.read_bytes() == REPO_GUIDE.read_bytes()


def test_the_guide_has_the_cited_sections():
    text = cgpi.method_guide().read_text(encoding="utf-8")
    assert text.startswith("# CGPI as implemented\n")
    for heading in ("## 6. What an update reports", "### 11.4 `mu` and `sigma`",
                    "### 11.5 `cgpi evidence-stats`", "## 10. Numerics"):
        assert heading in text, heading
