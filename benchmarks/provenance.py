"""Which code a benchmark measured: the checkout's git HEAD and its uncommitted package changes."""

from __future__ import annotations

import hashlib
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def provenance(root: str = ROOT) -> dict:
    """Git HEAD of the checkout and a hash of the package's uncommitted changes (None if clean)."""
    try:
        head = subprocess.run(
            ["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        diff = subprocess.run(
            ["git", "-C", root, "diff", "HEAD", "--", "fenics_membrane"],
            capture_output=True,
            text=True,
        ).stdout
    except OSError:
        return {"head": "?", "dirty": None}
    return {"head": head, "dirty": hashlib.sha1(diff.encode()).hexdigest()[:10] if diff else None}
