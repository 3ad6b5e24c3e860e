"""Every numeric flag of every subcommand refuses a bad value where it enters: exit code 2 and argparse's one-line
``nerfgym SUB: error: argument --x: ...``, from parsing alone (nothing runs, nothing is written).

The ranges come from two places: the config dataclass a flag feeds (its ``__post_init__`` is the oracle: the
command line refuses exactly what the config refuses, and any non-finite number), and, for the flags of the
command line's own, the table ``OWN`` below.
"""

import contextlib
import io
import math
from dataclasses import fields
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nerfgym.agents.augment import AugmentConfig
from nerfgym.bake import SurfaceBakeConfig
from nerfgym.capture import CaptureConfig
from nerfgym.cli import build_parser
from nerfgym.errors import ConfigError
from nerfgym.field.config import FieldConfig
from nerfgym.ingest.sfm import PosesConfig
from nerfgym.scale import MAX_SCALE, MIN_SCALE
from nerfgym.town import TownConfig

REQUIRED = {"town": ["--out", "o"], "fit": ["data", "--out", "o"], "eval": ["run"],
            "render": ["run", "--poses", "p", "--out", "o"], "bake": ["run", "--out", "o"],
            "collect": ["--out", "o.npz"], "reproduce": ["--out", "o"], "compare": ["a", "b"], "table": ["run"],
            "roads": ["--osm", "m.osm", "--out", "o.json"], "poses": ["images", "--out", "o"]}
"""The least each subcommand parses with."""

CONFIGS = {"town": (TownConfig, CaptureConfig), "fit": (FieldConfig,), "bake": (SurfaceBakeConfig,),
           "collect": (AugmentConfig,), "poses": (PosesConfig,)}
"""The configs whose fields a subcommand's flags are."""

BUILDS = {"collect": ["--perturbations", "5"]}
"""What makes a subcommand build all its configs (collect builds no AugmentConfig without perturbations)."""

OWN = {("fit", "--seed"): (int, 0), ("fit", "--tiles"): (int, 1), ("fit", "--tile-overlap"): (float, 0.0),
       ("eval", "--views"): (int, 1), ("collect", "--episodes"): (int, 1),
       ("collect", "--noise"): (float, 0.0), ("collect", "--wander"): (float, 0.0),
       ("collect", "--perturbations"): (int, 0), ("collect", "--seed"): (int, 0), ("collect", "--traffic"): (int, 0),
       ("reproduce", "--seed"): (int, 0), ("reproduce", "--seeds"): (int, 1), ("reproduce", "--workers"): (int, 1),
       ("reproduce", "--world-seed"): (int, 0), ("reproduce", "--dagger-iterations"): (int, 0),
       ("roads", "--corner-radius"): (float, 0.0),
       ("roads", "--lane-width"): (float, 0.0), ("reproduce", "--scale"): (float, MIN_SCALE, MAX_SCALE)}
"""The command line's own numeric flags: (kind, the least value allowed[, the largest])."""

SETTINGS = settings(max_examples=15, deadline=None)


@cache
def parser():
    return build_parser()


def subparsers():
    return next(a for a in parser()._actions if a.dest == "command").choices


def numeric_flags():
    """(subcommand, flag, action) of every flag that converts its value (type= other than str or a path)."""
    return [(name, action.option_strings[0], action) for name, sub in subparsers().items() for action in sub._actions
            if action.option_strings and action.type not in (None, str, Path)]


def config_field(sub, flag):
    """The config class and field that ``sub``'s ``flag`` feeds, or None."""
    return next(((cls, f) for cls in CONFIGS.get(sub, ()) for f in fields(cls)
                 if f"--{f.name.replace('_', '-')}" == flag), None)


def kind(sub, flag):
    """int or float: what ``sub``'s ``flag`` takes."""
    if (sub, flag) in OWN:
        return OWN[sub, flag][0]
    return float if "float" in str(config_field(sub, flag)[1].type) else int


def parse(sub, *argv):
    """(exit code, stderr, args): 0 and the parsed args, or argparse's exit code and message."""
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        try:
            return 0, "", parser().parse_args([sub, *REQUIRED[sub], *argv])
        except SystemExit as e:
            return e.code, stderr.getvalue(), None


def flag_args(action, text):
    """The command line that gives ``action`` the value ``text`` (in every place, for a flag of several)."""
    if action.nargs in (None, "?"):
        return [f"{action.option_strings[0]}={text}"]
    return [action.option_strings[0], *[text] * (action.nargs if isinstance(action.nargs, int) else 1)]


def assert_refused(sub, flag, code, err):
    assert code == 2, f"nerfgym {sub} {flag}: accepted"
    assert err.strip().splitlines()[-1].startswith(f"nerfgym {sub}: error: argument {flag}: "), err


def number_text(value):
    """``value`` written without an exponent, so that argparse never takes a negative number for a flag."""
    return str(value) if isinstance(value, int) else np.format_float_positional(value, trim="-")


def not_a_number(text):
    try:
        return not math.isfinite(float(text))
    except ValueError:
        return True


NOT_FINITE = st.sampled_from(["nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999"])
NOT_NUMBERS = st.text(max_size=8).filter(not_a_number)
FLAGS = [pytest.param(sub, flag, action, id=f"{sub} {flag}") for sub, flag, action in numeric_flags()]


def test_every_numeric_flag_has_a_range():
    """A flag feeds a config, whose __post_init__ says its range, or is in OWN."""
    assert [(sub, flag) for sub, flag, _ in numeric_flags() if (sub, flag) not in OWN
            and config_field(sub, flag) is None] == []


@pytest.mark.parametrize(("sub", "flag", "action"), FLAGS)
@SETTINGS
@given(text=NOT_FINITE | NOT_NUMBERS)
def test_non_finite_and_non_numbers_are_refused(sub, flag, action, text):
    assert_refused(sub, flag, *parse(sub, *flag_args(action, text))[:2])


@pytest.mark.parametrize(("sub", "flag", "action"), FLAGS)
def test_a_lone_double_dash_is_refused(sub, flag, action):
    """``--x=--``, which argparse turns into an empty list without calling the flag's type."""
    assert_refused(sub, flag, *parse(sub, *flag_args(action, "--"))[:2])


@pytest.mark.parametrize(("sub", "flag", "action"), [p for p in FLAGS if kind(*p.values[:2]) is int])
@SETTINGS
@given(value=st.floats(-1e6, 1e6).filter(lambda v: not v.is_integer()))
def test_integers_refuse_fractions(sub, flag, action, value):
    assert_refused(sub, flag, *parse(sub, *flag_args(action, number_text(value)))[:2])


@pytest.mark.parametrize(("sub", "flag", "action"), [p for p in FLAGS if (p.values[0], p.values[1]) in OWN])
@SETTINGS
@given(data=st.data())
def test_own_flags_refuse_values_out_of_their_range(sub, flag, action, data):
    number, least, most = (*OWN[sub, flag], math.inf)[:3]
    numbers = st.integers(-10**30, 10**30) if number is int else st.floats(-1e300, 1e300)
    value = data.draw(numbers | st.sampled_from([least - 1, least] + ([most, most + 1] if most < math.inf else [])))
    text = number_text(value)
    code, err, args = parse(sub, *flag_args(action, text))
    if not least <= value <= most:
        assert_refused(sub, flag, code, err)
    else:
        assert code == 0 and getattr(args, action.dest) == number(text), err


@pytest.mark.parametrize(("sub", "flag", "action"), [p for p in FLAGS if (p.values[0], p.values[1]) not in OWN])
@SETTINGS
@given(data=st.data())
def test_config_flags_refuse_what_their_config_refuses(sub, flag, action, data):
    """Negatives, zero, huge and ordinary values: refused, naming the flag, exactly where the config (or, for a
    seed, numpy's generators) would refuse them; accepted values reach the config unchanged."""
    cls, f = config_field(sub, flag)
    number = kind(sub, flag)
    numbers = st.integers(-10**30, 10**30) | st.sampled_from([0, -1, 1]) if number is int else (
        st.floats(-1e300, 1e300) | st.sampled_from([0.0, -0.0, -1.0, 0.5, 1.0, 1.5]))
    text = number_text(data.draw(numbers))
    argv = flag_args(action, text)
    value = number(text)
    if isinstance(f.default, tuple):
        value = tuple([value] * (action.nargs if isinstance(action.nargs, int) else 1))
    try:
        cls(**{f.name: value})
        refused = f.name == "seed" and value < 0
    except ConfigError:
        refused = True
    code, err, args = parse(sub, *BUILDS.get(sub, []), *argv)
    if refused:
        assert_refused(sub, flag, code, err)
    else:
        assert code == 0, err
        configs = [getattr(args, name) for name in vars(args) if name.endswith("_config")]
        assert any(getattr(c, f.name) == value for c in configs if isinstance(c, cls))


def test_defaults_parse_into_default_configs():
    assert parse("town")[2].town_config == TownConfig() and parse("town")[2].capture_config == CaptureConfig()
    assert parse("fit")[2].field_config == FieldConfig() and parse("bake")[2].bake_config == SurfaceBakeConfig()
    assert parse("collect")[2].augment_config is None
    assert parse("collect", "--perturbations", "7")[2].augment_config == AugmentConfig(views=7)


def test_combinations_name_the_flag_that_would_fix_them():
    """Three coarse stages need three upsampling steps: refused alone, naming the flag, accepted with them; then a
    resolution too small for three stages is the flag to blame. Two flags wrong at once: the config's message."""
    assert_refused("fit", "--coarse-stages", *parse("fit", "--coarse-stages", "3")[:2])
    stages = ["--coarse-stages", "3", "--upsample-steps", "1", "2", "3"]
    assert parse("fit", *stages)[0] == 0
    code, err, _ = parse("fit", *stages, "--resolution", "32")
    assert_refused("fit", "--resolution", code, err)
    assert "resolution 32 is too small" in err
    code, err, _ = parse("town", "--grid", "2", "--block", "-1")
    assert code == 2 and err.splitlines()[-1].startswith("nerfgym town: error: TownConfig.grid must be >= 3")
