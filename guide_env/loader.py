"""The YAML loader that validates every config dataclass.

:func:`build` makes any config dataclass from a nested mapping (the env's, the MPC's, the map
files', the training stages'): a key that is not a field, a value of the wrong type, a
non-finite float or a value outside the range its field declares (:func:`param`) is a
``ConfigError`` naming the dotted key and the range.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration key or value; the message names it."""


# ------------------------------------------------------------------------ declared ranges
@dataclass(frozen=True)
class Range:
    """What a field's value must be; :func:`param` declares it, :func:`build` enforces it.

    ``gt``/``ge``/``lt``/``le`` bound a number and ``choices`` lists the allowed values, of the
    value or of each item of a list; ``n`` is a list's length; ``low_high`` makes a list a
    ``[low, high]`` pair with low <= high; ``check(value)`` judges the whole value and returns
    what is wrong with it ("must be ...") or None.
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[Any, ...] | None = None
    n: int | None = None
    low_high: bool = False
    check: Callable[[Any], str | None] | None = None

    def validate(self, value: Any, name: str) -> None:
        """Raise a ``ConfigError`` naming ``name`` if ``value`` is out of range."""
        if isinstance(value, (list, tuple)):
            if self.n is not None and len(value) != self.n:
                raise ConfigError(f"{name}: must be a list of {self.n}, got {value!r}")
            if self.low_high and not (len(value) == 2 and value[0] <= value[1]):
                raise ConfigError(f"{name}: must be [low, high] with low <= high, got {value!r}")
            for i, item in enumerate(value):
                self._validate_item(item, f"{name}[{i}]")
        else:
            self._validate_item(value, name)
        problem = self.check(value) if self.check is not None else None
        if problem:
            raise ConfigError(f"{name}: {problem}, got {value!r}")

    def _validate_item(self, value: Any, name: str) -> None:
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"{name}: must be one of {self.choices}, got {value!r}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and not self._in_bounds(value):
            raise ConfigError(f"{name}: must be {self._bounds()}, got {value!r}")

    def _in_bounds(self, v: float) -> bool:
        return ((self.gt is None or v > self.gt) and (self.ge is None or v >= self.ge)
                and (self.lt is None or v < self.lt) and (self.le is None or v <= self.le))

    def _bounds(self) -> str:
        """The bounds in words: > 0, <= 1, in [0, 1], in (0, 1]."""
        lo = (">", "(", self.gt) if self.gt is not None else (">=", "[", self.ge) if self.ge is not None else None
        hi = ("<", ")", self.lt) if self.lt is not None else ("<=", "]", self.le) if self.le is not None else None
        if lo and hi:
            return f"in {lo[1]}{lo[2]:g}, {hi[2]:g}{hi[1]}"
        op, _, bound = lo or hi  # type: ignore[misc]
        return f"{op} {bound:g}"


def param(default: Any = dataclasses.MISSING, *, gt: float | None = None, ge: float | None = None,
          lt: float | None = None, le: float | None = None, choices: tuple[Any, ...] | None = None,
          n: int | None = None, low_high: bool = False, check: Callable[[Any], str | None] | None = None) -> Any:
    """A dataclass field with its declared :class:`Range` (a list default is copied per instance;
    no default makes the key required)::

        K: float = param(200.0, gt=0)                        # rope.K: must be > 0, got -5.0
        detect_dropout: float = param(0.02, ge=0, le=1)      # must be in [0, 1]
        lidar_beams: int = param(72, ge=1)
        traction: str = param("fcd", choices=("fcd", "elastic", "inelastic"))
        accel_max: list[float] = param([1.0, 1.0, 2.0], gt=0, n=3)
        step_hz: list[float] = param([1.6, 2.0], gt=0, low_high=True)
    """
    meta = {"range": Range(gt, ge, lt, le, None if choices is None else tuple(choices), n, low_high, check)}
    if isinstance(default, (list, dict, set)):
        return field(default_factory=lambda: copy.copy(default), metadata=meta)
    return field(default=default, metadata=meta)


def positive(default: Any = dataclasses.MISSING, **more: Any) -> Any:
    """``param(default, gt=0, ...)``: rates, stiffnesses, radii, time limits."""
    return param(default, gt=0, **more)


def nonnegative(default: Any = dataclasses.MISSING, **more: Any) -> Any:
    """``param(default, ge=0, ...)``: noise sigmas, dampings, weights."""
    return param(default, ge=0, **more)


# --------------------------------------------------------------------------------- loader
def build(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "",
          implicit: Mapping[Any, Range] | None = None) -> T:
    """Make dataclass ``cls`` from a nested mapping; ``prefix`` ("mpc.", "rope.") starts the
    dotted keys errors name.

    Rejects unknown keys, missing required ones, wrong types, non-finite floats and values
    outside their field's :class:`Range`; ``implicit`` gives the range of fields that declare
    none, by type hint (``{int: Range(ge=1)}``). A ``ConfigError`` from ``cls``'s own
    ``__post_init__`` (keys relative to ``cls``) gets ``prefix`` too. Values not given keep the
    field defaults, which are not checked.
    """
    where = prefix.rstrip(".")
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'config'}: must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in fields:
            raise ConfigError(f"{name}: unknown key; allowed here: {sorted(fields)}")
        kwargs[key] = _coerce(hints[key], value, name, implicit)
        declared = fields[key].metadata.get("range") or (implicit or {}).get(hints[key])
        if declared is not None:
            declared.validate(kwargs[key], name)
    required = [n for n, f in fields.items()
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]  # type: ignore[misc]
    missing = sorted(set(required) - set(kwargs))
    if missing:
        raise ConfigError(f"{where + ': ' if where else ''}lacks required keys {missing}")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise ConfigError(f"{prefix}{e}") from None


def _coerce(hint: Any, value: Any, name: str, implicit: Mapping[Any, Range] | None = None) -> Any:
    if dataclasses.is_dataclass(hint):
        return build(hint, value, prefix=f"{name}.", implicit=implicit)
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: must be a list, got {value!r}")
        return [_coerce(item, v, f"{name}[{i}]", implicit) for i, v in enumerate(value)]
    if origin is tuple:
        items = typing.get_args(hint)
        variadic = len(items) == 2 and items[1] is Ellipsis
        if not isinstance(value, (list, tuple)) or (not variadic and len(value) != len(items)):
            size = "" if variadic else f" of {len(items)}"
            raise ConfigError(f"{name}: must be a list{size}, got {value!r}")
        kinds = [items[0]] * len(value) if variadic else items
        return tuple(_coerce(k, v, f"{name}[{i}]", implicit) for i, (k, v) in enumerate(zip(kinds, value)))
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(hint):
            return None
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: must be true or false, got {value!r}")
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be a finite number, got {value!r}")
        if hint is int and not float(value).is_integer():
            raise ConfigError(f"{name}: must be an integer, got {value!r}")
        return hint(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: must be a string, got {value!r}")
        return value
    return value


def merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``overrides`` into a copy of ``base``."""
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def read_yaml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The mapping a YAML file holds ({} if empty); errors name the file as ``what``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{what} {path} is not valid YAML: {e}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path} must hold a mapping at the top level")
    return data
