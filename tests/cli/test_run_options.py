"""``fenics-membrane run``'s options: each names a field of the run parameters and sets it
and only it, beside a config file's values."""

from fenics_membrane.params import RunParams


def _run_parser():
    import argparse

    from fenics_membrane.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["run"]


def test_every_run_option_names_a_field_of_the_run_parameters():
    import dataclasses

    p = RunParams()
    dests = [a.dest for a in _run_parser()._actions if "." in a.dest]
    assert len(dests) == 36  # + --coarse-level, --error-bar, --accuracy, --adapt(-vertices), …
    for dest in dests:
        section, name = dest.split(".")
        assert name in {f.name for f in dataclasses.fields(getattr(p, section))}, dest


def test_run_options_set_their_fields_and_only_those(tmp_path):
    from fenics_membrane.cli import build_parser, params_from_args

    def parse(*a):
        return params_from_args(build_parser().parse_args(["run", *a]))

    assert parse() == RunParams()
    given = parse(
        "--area",
        "1.3",
        "--volume",
        "0.7",
        "--level",
        "3",
        "--initial",
        "oblate",
        "--aspect",
        "0.5",
        "--seed-depth",
        "0.1",
        "--seed-aspect",
        "2",
        "--refine",
        "1",
        "--perturb",
        "0.01",
        "--perturb-seed",
        "3",
        "--no-container",
        "--stiffness",
        "2e3",
        "--contact",
        "--contact-h",
        "0.1",
        "--quadrupole",
        "0.02",
        "--scheme",
        "dziuk",
        "--solver",
        "gmres-block",
        "--max-steps",
        "7",
        "--tol",
        "1e-5",
        "--ramp-steps",
        "9",
        "--remesh",
        "11",
        "--out",
        "o",
        "--no-picture",
    )
    expected = (
        RunParams()
        .replace("target", a=1.3, v=0.7)
        .replace(
            "initial",
            level=3,
            shape="oblate",
            aspect=0.5,
            seed_depth=0.1,
            seed_aspect=2.0,
            refine=1,
            perturb=0.01,
            perturb_seed=3,
        )
        .replace("container", enabled=False, stiffness=2e3)
        .replace("contact", enabled=True, length=0.1)
        .replace("quadrupole", target=0.02)
        .replace(
            "stepper",
            scheme="dziuk",
            max_steps=7,
            tol=1e-5,
            ramp_steps=9,
            remesh_min_angle_deg=11.0,
            remesh_auto=False,  # an explicit --remesh wins over the automatic switch
        )
        .replace("solver", method="gmres-block")
        .replace("output", out="o", picture=False)
    )
    assert given == expected
    assert parse("--volume", "free").target.v is None
    assert parse("--no-contact") == RunParams().replace("contact", enabled=False, auto=False)
    newton = RunParams().replace("stepper", finish="newton", newton_from=1e-3)
    assert parse("--finish", "newton", "--newton-from", "1e-3") == newton
    cfg = tmp_path / "c.toml"
    cfg.write_text("[stepper]\nmax_steps = 12\n[target]\na = 1.2\n")
    from_file = RunParams().replace("target", a=1.1).replace("stepper", max_steps=12)
    assert parse("--config", str(cfg), "--area", "1.1") == from_file
