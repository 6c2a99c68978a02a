"""Parameter specs (amscr_ros.params): validation, messages, dataclass metadata. No ROS."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from amscr_ros.errors import InputError
from amscr_ros.params import (
    ParameterError,
    ParamSpec,
    nearest_name,
    replace_spec,
    spec_field,
    specs_of,
    unknown_name_message,
    validate_fields,
    validate_values,
)
from amscr_ros.validation import SMALLEST_NORMAL, validate_positive

RATE = ParamSpec("rate_hz", 200.0, "step rate", unit="Hz", low=1.0, high=2000.0, read_only=False)


def test_float_spec_accepts_ints_and_returns_floats() -> None:
    out = RATE.validate(500)
    assert out == 500.0 and type(out) is float
    assert RATE.validate(np.float32(2.5)) == 2.5
    assert RATE.validate(1.0) == 1.0 and RATE.validate(2000.0) == 2000.0  # closed bounds


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (5000.0, "parameter rate_hz must be in [1, 2000] Hz, got 5000 Hz"),
        (0.5, "parameter rate_hz must be in [1, 2000] Hz, got 0.5 Hz"),
        ("fast", "parameter rate_hz must be a number in [1, 2000] Hz, got 'fast'"),
        (True, "parameter rate_hz must be a number in [1, 2000] Hz, got True"),
        (math.nan, "parameter rate_hz must be a finite number in [1, 2000] Hz, got nan"),
        (math.inf, "parameter rate_hz must be a finite number in [1, 2000] Hz, got inf"),
        (None, "parameter rate_hz must be a number in [1, 2000] Hz, got None"),
    ],
)
def test_float_spec_refuses_with_one_line_naming_it(value: object, text: str) -> None:
    with pytest.raises(ParameterError) as info:
        RATE.validate(value)
    assert str(info.value) == text
    assert "\n" not in str(info.value)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)


def test_open_bounds_infinity_and_subnormals() -> None:
    timeout = ParamSpec(
        "command_timeout_s", 0.5, "watchdog", unit="s", low=0.0, low_open=True, allow_inf=True
    )
    assert timeout.validate(math.inf) == math.inf
    assert timeout.allowed() == "(0, inf] s"
    with pytest.raises(ParameterError, match=r"must be in \(0, inf\] s, got 0 s"):
        timeout.validate(0.0)
    with pytest.raises(ParameterError, match="subnormal"):
        timeout.validate(1e-320)
    with pytest.raises(ParameterError, match="must be a number in"):
        timeout.validate(math.nan)
    capped = ParamSpec("x", 0.5, "x", low=0.0, high=1.0, high_open=True)
    with pytest.raises(ParameterError, match=r"\[0, 1\)"):
        capped.validate(1.0)


def test_int_bool_string_and_list_kinds() -> None:
    width = ParamSpec("width_px", 640, "image width", unit="px", low=16, high=10000)
    assert width.kind == "int" and width.validate(np.int64(320)) == 320
    with pytest.raises(ParameterError, match="must be a whole number in"):
        width.validate(640.0)
    with pytest.raises(ParameterError, match=r"must be in \[16, 10000\], got 8"):
        width.validate(8)
    flag = ParamSpec("auto_enable", True, "enable at start")
    assert flag.kind == "bool" and flag.validate(False) is False
    with pytest.raises(ParameterError, match="must be true or false, got 1"):
        flag.validate(1)
    comp = ParamSpec("compression", "none", "chunk compression", choices=("none", "zstd"))
    with pytest.raises(
        ParameterError, match=r"one of none, zstd, got 'zstf' \(did you mean 'zstd'"
    ):
        comp.validate("zstf")
    with pytest.raises(ParameterError, match="must be one of none, zstd, got 5"):
        comp.validate(5)
    name = ParamSpec("scene", "ideal", "scene", nonempty=True)
    with pytest.raises(ParameterError, match="non-empty"):
        name.validate("  ")
    topics = ParamSpec("topics", ["/a", "/b"], "topics", nonempty=True)
    assert topics.kind == "str_list" and topics.validate(("/a",)) == ["/a"]
    with pytest.raises(ParameterError, match=r"parameter topics\[1\] must be a string"):
        topics.validate(["/a", 3])
    with pytest.raises(ParameterError, match="non-empty list"):
        topics.validate([])


def test_extra_rule_and_kind_for_a_default_known_later() -> None:
    bag = ParamSpec(
        "bag_name", "", "bag", check=lambda v: "must not be a path" if "/" in v else None
    )
    with pytest.raises(ParameterError, match="parameter bag_name must not be a path"):
        bag.validate("a/b")
    later = ParamSpec(
        "table_magnitude_a_per_m", None, "table", kind="float", low=0.0, low_open=True
    )
    assert later.default is None and later.validate(3) == 3.0
    assert replace_spec((later,), later.name, default=30000.0)[0].default == 30000.0
    with pytest.raises(TypeError, match="kind"):
        ParamSpec("x", None, "no kind")
    with pytest.raises(TypeError, match="default of parameter bad"):
        ParamSpec("bad", 5000.0, "refused default", low=0.0, high=1.0)


def test_unknown_names_get_the_nearest_valid_one() -> None:
    known = ["current_limit_a", "rate_hz", "ramp_tau_s"]
    assert nearest_name("current_limt_a", known) == "current_limit_a"
    assert nearest_name("zzz", known) is None
    msg = unknown_name_message("current_limt_a", known)
    assert msg.startswith("unknown parameter 'current_limt_a'; did you mean 'current_limit_a'?")
    specs = (RATE, ParamSpec("ramp_tau_s", 0.05, "ramp", low=0.0, high=60.0))
    with pytest.raises(ParameterError, match="did you mean 'rate_hz'"):
        validate_values(specs, {"rate_h": 5.0})
    assert validate_values(specs, {"rate_hz": 100}) == {"rate_hz": 100.0, "ramp_tau_s": 0.05}


def test_describe_says_range_default_and_mode() -> None:
    text = RATE.describe()
    assert "[1, 2000] Hz" in text and "default 200" in text and "run time" in text


class OptionsError(InputError):
    pass


@dataclasses.dataclass(frozen=True)
class Options:
    step_mm: float = spec_field(1.0, "step", unit="mm", low=0.1, high=5.0)
    length_mm: float | None = spec_field(25.0, "length", unit="mm", low=0.0, optional=True)
    cap: str = spec_field("round", "cap", choices=("round", "flat"))
    other: int = 3  # no spec: not checked

    def __post_init__(self) -> None:
        validate_fields(self, error=OptionsError)


def test_dataclass_fields_carry_their_spec() -> None:
    names = [s.name for s in specs_of(Options)]
    assert names == ["step_mm", "length_mm", "cap"]
    assert Options().step_mm == 1.0
    assert Options(step_mm=2).step_mm == 2.0 and type(Options(step_mm=2).step_mm) is float
    assert Options(length_mm=None).length_mm is None
    with pytest.raises(OptionsError, match=r"Options.step_mm must be in \[0.1, 5\] mm, got 9 mm"):
        Options(step_mm=9.0)
    with pytest.raises(OptionsError, match="Options.cap must be one of round, flat"):
        Options(cap="pointy")


def test_validate_positive_refuses_zero_subnormals_and_unmeaningful_values() -> None:
    assert validate_positive("thickness (mm)", 0.5, low=1e-6, unit="mm") == 0.5
    for bad in (0.0, -1.0, 1e-320, math.inf, math.nan):
        with pytest.raises(InputError, match="thickness"):
            validate_positive("thickness (mm)", bad, unit="mm")
    with pytest.raises(InputError, match="subnormal"):
        validate_positive("E (Pa)", 1e-320)
    assert validate_positive("E (Pa)", SMALLEST_NORMAL) == SMALLEST_NORMAL
    with pytest.raises(InputError, match=r"must be in \[1e-06, inf\) mm, got 1e-300 mm"):
        validate_positive("thickness (mm)", 1e-300, low=1e-6, unit="mm")


def test_config_check_refuses_a_name_that_names_no_file(tmp_path) -> None:
    from amscr_ros.params import config_check

    scene = ParamSpec("scene", "ideal", "scene", check=config_check("scenes", "scene"))
    assert scene.validate("noisy_coils") == "noisy_coils"
    with pytest.raises(ParameterError, match=r"parameter scene names no scene: scene 'nope' "):
        scene.validate("nope")
    (tmp_path / "mine.yaml").write_text("{}\n")
    assert scene.validate(str(tmp_path / "mine.yaml"))
    with pytest.raises(ParameterError, match="scene file not found"):
        scene.validate(str(tmp_path / "missing.yaml"))
    rig = ParamSpec("rig_config", "", "rig file", check=config_check("", "rig config"))
    assert rig.validate("") == ""  # empty: the default file
