"""``fenics-membrane config``: the commented defaults, read back as the defaults."""

import os
import subprocess

from fenics_membrane.params import RunParams
from tests.cli.conftest import EXE, cli, error_line


def test_config_prints_valid_commented_defaults(tmp_path):
    code, out, err = cli("config")
    assert code == 0 and out.startswith("#")
    cfg = tmp_path / "c.toml"
    cfg.write_text(out)
    assert RunParams.from_toml(str(cfg)) == RunParams()
    cfg.write_text("[stepper]\nmax_stepz = 3\n")
    code, _, err = cli("run", "--config", str(cfg))
    assert (
        code == 2
        and error_line(err) == "fenics-membrane: error: unknown option(s) in [stepper]: 'max_stepz'"
    )


def test_config_into_a_closed_pipe_exits_quietly():
    """``fenics-membrane config | head -1``: the reader has gone before the text is written
    (here: the pipe's read end is closed first, so the write fails every time)."""
    r, w = os.pipe()
    os.close(r)
    p = subprocess.run(EXE + ["config"], stdout=w, stderr=subprocess.PIPE, text=True)
    os.close(w)
    assert (p.returncode, p.stderr) == (141, "")
