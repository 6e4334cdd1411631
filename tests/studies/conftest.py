"""Set-up shared by the study tests: one small real run made through the grid runner, and
checks of a PNG file and of a markdown grid."""

import os

import pytest

from fenics_membrane.studies import sweep
from fenics_membrane.studies.table1 import table1_params


@pytest.fixture(scope="session")
def small_run(tmp_path_factory):
    """One confined level-2 run of the Table 1 protocol, 25 steps, through run_grid's spawned
    worker: (its grid directory, its summary)."""
    out = tmp_path_factory.mktemp("grid")
    make = table1_params(level=2, max_steps=25)
    res = sweep.run_grid([(1.2, 0.8)], make, str(out), workers=1)
    return out, res[(1.2, 0.8)]


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def is_png(path) -> bool:
    """Whether ``path`` is a PNG file with more in it than an empty canvas (> 2 kB)."""
    with open(path, "rb") as f:
        head = f.read(8)
    return head == PNG_MAGIC and os.path.getsize(path) > 2000


def md_grid(text: str) -> dict:
    """{first cell: the other cells} of every markdown table line of ``text``."""
    rows = [ln.strip()[1:-1].split(" | ") for ln in text.splitlines() if ln.startswith("| ")]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}
