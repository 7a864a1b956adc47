"""The stage contract (shared/SCHEMA.md) as a table of rules: for each schema, every
property motiongraph reads, with its kind (attribute or relationship), its value type, its
variability and its range, and the check of one property against its rule.

stage_checks.py walks the table over a stage (with the geometry, transform and target
checks beside it); read.py reads only what that walk has passed. Values are only looked at,
never converted, until their type is known to be right: a float authored where a vector3f
belongs names both types instead of failing later in numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd

from motiongraph.core.errors import ContractError, Problem
from motiongraph.usd.tokens import (
    ARROW_TYPE,
    NS,
    PATH_TYPE,
    SCATTER_TYPE,
    SCENE_TYPE,
    TEMPLATE_API,
)

# Documented limits (README, "Valid ranges"). Coordinates and scales are bounded so that
# every product the analysis and the writer take stays far inside float32; counts and
# lengths so that a typo (a count of 10^9) is an error, not a run that fills the memory.
MAX_COORDINATE = 1e9  # stage units, any point of a template, region or route
MAX_SCALE = 1e4  # motionGraph:scaleRange
MAX_WEIGHT = 1e6  # motionGraph:constraintWeight, transitionWeight
MAX_SPEED = 1e9  # motionGraph:maxSpeed, stage units per second
MIN_RADIUS, MAX_RADIUS = 1e-6, 1e12  # a radius > 0 lies in this range
MAX_COUNT = 100_000  # instances of one template in a scatter, or on one path
MAX_FRAMES = 100_000  # output length
MIN_FRAMES = 2  # one frame has no transition to search
MAX_SEED = 2**31 - 1  # USD's int
# A feature or force may exceed length 1 by float rounding only.
LENGTH_TOLERANCE = 1e-5


def raise_first(problems: list[Problem]) -> None:
    """The first problem as a one-line ContractError (saying how many more there are)."""
    if problems:
        raise ContractError(problems[0], more=len(problems) - 1)


# ---------------------------------------------------------------------------- values

# A check takes a value whose type is right and where it was found (" at time 20", or ""
# for the default) and returns None when the value is valid, else what is wrong and valid.
Check = Callable[[object, str], "str | None"]


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def int_range(low: int, high: int = MAX_SEED, zero: bool = False) -> Check:
    """An int in [low, high] (or 0, which chooses automatically, when `zero`)."""

    def check(value: object, at: str) -> str | None:
        if _is_int(value) and (low <= value <= high or (zero and value == 0)):
            return None
        bound = f"an int >= {low}" + (f" and <= {high}" if high < MAX_SEED else "")
        return f"{value!r}{at} is not valid; it must be {'0 or ' if zero else ''}{bound}"

    return check


def float_range(low: float, high: float, above: bool = False, zero: bool = False) -> Check:
    """A finite number in [low, high] ((low, high] when `above`; 0 as well when `zero`)."""

    def check(value: object, at: str) -> str | None:
        number = float(value)
        inside = low < number <= high if above else low <= number <= high
        if (math.isfinite(number) and inside) or (zero and number == 0):
            return None
        if zero:
            bound = f"0 or a finite number from {low:g} to {high:g}"
        else:
            bound = f"{'>' if above else '>='} {low:g} and <= {high:g}, and finite"
        return f"{_number(value)}{at} is not valid; it must be {bound}"

    return check


def unit_vector(what: str) -> Check:
    """A direction times a strength in [0, 1]: finite, length at most 1."""

    def check(value: object, at: str) -> str | None:
        vector = np.array(value, dtype=np.float64)
        where = f"the {what}{at or ' at its default'}"
        if not np.isfinite(vector).all():
            return (
                f"{where} is {_vector(vector)}, not finite; its length is the normalized "
                "strength and must lie in [0, 1]"
            )
        length = float(np.sqrt(np.sum(vector * vector)))
        if length > 1 + LENGTH_TOLERANCE:
            return (
                f"{where} has length {length:g}; its length is the normalized strength and "
                "must lie in [0, 1]"
            )
        return None

    return check


def scale_range(value: object, at: str) -> str | None:
    low, high = (float(v) for v in value)
    if all(math.isfinite(v) for v in (low, high)) and 0 < low <= high <= MAX_SCALE:
        return None
    return f"({low:g}, {high:g}){at} is not a valid range; it needs 0 < min <= max <= {MAX_SCALE:g}"


def counts(value: object, at: str) -> str | None:
    items = [int(c) for c in value]
    if any(c < 0 for c in items):
        return f"{items}{at} has a negative count; each count must be an int in [0, {MAX_COUNT}]"
    if any(c > MAX_COUNT for c in items):
        return f"{items}{at} has a count above {MAX_COUNT}; each count must be in [0, {MAX_COUNT}]"
    return None


def normalized(value: object, at: str) -> str | None:
    number = float(value)
    if math.isfinite(number) and 0 <= number <= 1:
        return None
    return f"{_number(value)}{at} is outside [0, 1]; the speed is normalized"


def anything(value: object, at: str) -> str | None:
    return None


@dataclass(frozen=True)
class Rule:
    """One contract property: its value type, whether it may be time-sampled, its range."""

    name: str
    type: Sdf.ValueTypeName | None  # None: a relationship
    sampled: bool = False
    check: Check = anything


RULES: dict[str, tuple[Rule, ...]] = {
    TEMPLATE_API: (
        Rule("feature", Sdf.ValueTypeNames.Vector3f, True, unit_vector("feature")),
        Rule("motionType", Sdf.ValueTypeNames.Token),
        Rule("vertexGroups", Sdf.ValueTypeNames.Int, check=int_range(0)),
        Rule("components", Sdf.ValueTypeNames.Int, check=int_range(0)),
        Rule("window", Sdf.ValueTypeNames.Int, check=int_range(1, MAX_FRAMES)),
        Rule("orientation", Sdf.ValueTypeNames.Token),
        Rule("maxSpeed", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_SPEED, above=True)),
    ),
    ARROW_TYPE: (
        Rule("force", Sdf.ValueTypeNames.Vector3f, True, unit_vector("force")),
        Rule(
            "radius", Sdf.ValueTypeNames.Float, check=float_range(MIN_RADIUS, MAX_RADIUS, zero=True)
        ),
    ),
    PATH_TYPE: (
        Rule("curve", None),
        Rule("template", None),
        Rule("count", Sdf.ValueTypeNames.Int, check=int_range(1, MAX_COUNT)),
        Rule("speed", Sdf.ValueTypeNames.Float, True, normalized),
        Rule("loop", Sdf.ValueTypeNames.Bool),
    ),
    SCATTER_TYPE: (
        Rule("region", None),
        Rule("templates", None),
        Rule("counts", Sdf.ValueTypeNames.IntArray, check=counts),
        Rule("seed", Sdf.ValueTypeNames.Int),  # any int: placement masks it
        Rule("scaleRange", Sdf.ValueTypeNames.Float2, check=scale_range),
    ),
    SCENE_TYPE: (
        Rule("frames", Sdf.ValueTypeNames.Int, check=int_range(MIN_FRAMES, MAX_FRAMES, zero=True)),
        Rule("constraintWeight", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_WEIGHT)),
        Rule("transitionWeight", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_WEIGHT)),
        Rule("seed", Sdf.ValueTypeNames.Int, check=int_range(0)),
    ),
}


# ---------------------------------------------------------------------------- time


def valid_rate(rate: float) -> bool:
    """A time codes (or frames) per second USD can scale time samples by."""
    return math.isfinite(rate) and rate > 0


def check_length(length: int, prim: str, property: str = "") -> None:
    """The output length compose would use (from --frames, the scene prim's property or the
    stage's time range) is in the valid range."""
    if not MIN_FRAMES <= length <= MAX_FRAMES:
        raise ContractError(
            Problem(
                prim,
                property,
                f"gives an output of {length} frames; it must be in [{MIN_FRAMES}, "
                f"{MAX_FRAMES}] (set motionGraph:frames on a MotionGraphScene, or the "
                "stage's startTimeCode and endTimeCode)",
            )
        )


# ---------------------------------------------------------------------------- one property


def check_rule(prim: Usd.Prim, rule: Rule) -> list[Problem]:
    """The property's problem with its rule: kind, type, variability, value, range."""
    name = NS + rule.name
    wrong_kind = _authored_kind(prim, name, want_attribute=rule.type is not None)
    if wrong_kind:
        return [Problem(str(prim.GetPath()), name, wrong_kind)]
    if rule.type is None:
        return []
    attr = prim.GetAttribute(name)
    found = check_type(attr, rule.type)
    if found:
        return [Problem(str(prim.GetPath()), name, found)]
    times = attr.GetTimeSamples()
    if times and not rule.sampled:
        return [
            Problem(
                str(prim.GetPath()),
                name,
                f"is time-sampled ({len(times)} samples); it is uniform: give one value "
                "without timeSamples",
            )
        ]
    if rule.type == Sdf.ValueTypeNames.Token:
        return _check_token(prim, attr)
    for t in [Usd.TimeCode.Default(), *times]:
        value = attr.Get(t)
        if value is None:
            if isinstance(t, Usd.TimeCode) and times:
                continue  # only samples authored
            return [Problem(str(prim.GetPath()), name, _no_value())]
        message = rule.check(value, "" if isinstance(t, Usd.TimeCode) else f" at time {t:g}")
        if message:
            return [Problem(str(prim.GetPath()), name, message)]
    return []


def _check_token(prim: Usd.Prim, attr: Usd.Attribute) -> list[Problem]:
    value = attr.Get()
    allowed = list(attr.GetMetadata("allowedTokens") or [])
    if value is None:
        return [Problem(str(prim.GetPath()), attr.GetName(), _no_value())]
    if allowed and value not in allowed:
        valid = ", ".join(f"'{a}'" for a in allowed)
        return [
            Problem(
                str(prim.GetPath()),
                attr.GetName(),
                f"'{value}' is not a valid token; valid: {valid}",
            )
        ]
    return []


def _authored_kind(prim: Usd.Prim, name: str, want_attribute: bool) -> str | None:
    """A relationship authored where the contract has an attribute, or the other way
    round (USD then silently reads the schema's fallback, or nothing)."""
    wanted, other = (
        (Sdf.AttributeSpec, "a relationship")
        if want_attribute
        else (Sdf.RelationshipSpec, "an attribute")
    )
    for spec in prim.GetPrimStack():
        prop = spec.properties.get(name)
        if prop is not None and not isinstance(prop, wanted):
            should = "an attribute" if want_attribute else "a relationship (rel)"
            return f"is authored as {other} in @{spec.layer.identifier}@; it must be {should}"
    return None


def check_type(attr: Usd.Attribute, expected: Sdf.ValueTypeName) -> str | None:
    """The value type of every authored opinion must be the contract's (a role such as
    vector3f for float3 may differ: the values are the same)."""
    for spec in attr.GetPropertyStack(Usd.TimeCode.EarliestTime()):
        if not isinstance(spec, Sdf.AttributeSpec):
            return (
                f"is authored as a relationship in @{spec.layer.identifier}@; it must be an "
                f"attribute of type {expected}"
            )
        found = spec.typeName
        if found.type != expected.type:
            return (
                f"is authored as {found} in @{spec.layer.identifier}@; its type must be {expected}"
            )
    return None


def _no_value() -> str:
    return (
        "has no value; is the motionGraph schema plugin registered (import motiongraph, or "
        "PXR_PLUGINPATH_NAME)?"
    )


def _number(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _vector(vector: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:g}" for v in vector.tolist()) + ")"
