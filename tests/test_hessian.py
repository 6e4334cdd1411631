"""validation.hessian: the second variation at a converged free vesicle against the continuum."""
import numpy as np
import pytest

from fenics_membrane.cli import main as cli_main
from validation.hessian import second_variation


@pytest.fixture(scope="module")
def near_sphere(tmp_path_factory):
    """The free vesicle at ν = 0.98, level 3, converged to 1e-6."""
    out = str(tmp_path_factory.mktemp("h") / "free98")
    assert cli_main(["run", "--area", "1", "--volume", "0.98", "--initial", "prolate", "--no-container", "--level", "3",
                     "--no-picture", "--quiet", "--out", out]) == 0
    return out


def test_a_stable_free_vesicle_has_a_positive_normal_hessian_led_by_an_l2_mode(near_sphere):
    """Continuum: the prolate is the stable minimum at ν = 0.98 (Seifert, Berndl & Lipowsky 1991)
    and its softest shape mode, A and V held and rigid motions removed, is the l = 2 deformation
    towards the oblate (on the sphere −Δ Y_lm = l(l+1) Y_lm: wavenumber² 6). Both hold for the
    normal Hessian of the discrete model; the mode's largest share is spread (no vertex mode)."""
    r = second_variation(near_sphere, n_modes=3)
    assert r["normal_force_rms"] < 1e-6
    assert r["normal_negative"] == 0
    low = r["normal_modes"][0]
    assert low["mu"] > 0 and 5 < low["wavenumber2"] < 8 and low["localisation"] < 3
    assert r["normal_modes"][1]["mu"] > 5 * low["mu"]          # the next modes are l ≥ 3 or stiffer
