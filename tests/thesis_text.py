"""Extracts of the thesis text (../shared/seed) that tests read; they skip where it is not beside
the checkout."""

import pytest

from conftest import SHARED


def thesis_extracts():
    seed = SHARED / "seed" / "000_4124414fad4814a3.txt"
    if not seed.exists():
        pytest.skip("the thesis text is not beside this checkout")
    t = seed.read_text()
    parts = []
    for start, end in (("inst skeleton 1 {", "Figure 5.8"), ("inst bone 5", "Figure 5.9"),
                       ("inst model 297", "Figure 5.10")):
        a = t.index(start)
        parts.append(t[a:t.index(end, a)])
    return "\n".join(parts)
