"""Description layer: a TOML file becomes frozen dataclasses, all in SI units.

The file format is documented in the README. Every value is checked at load; a bad
value raises :class:`~ersa.errors.ConfigError` naming the file, the dotted key and the
problem, and an unknown key is an error so that a typo cannot pass silently.

Dampers and controllers are plug-ins: a damper module registers its dataclass with
:func:`register_damper` (and its controller types with :func:`register_controller`),
and the loader builds it from the ``[dampers.NAME]`` table by the dataclass's fields.

A description may also bring its own damper or controller class from Python code, as
``type = "PLUGIN:Class"`` where ``PLUGIN`` is declared in the file's top-level
``[plugins]`` table (a ``.py`` file relative to the description, or a module name). This
runs that file's code, like importing it: the declaration is the explicit choice to do
so. A plugin is imported only when a damper that uses it is selected
(:meth:`Config.damper`), with its standard output sent to standard error.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import importlib
import importlib.util
import math
import sys
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ersa.errors import ConfigError, Terminated
from ersa.rfa.approximation import MAX_LAGS, RationalFunctionApproximation
from ersa.rfa.constraints import FitConstraints
from ersa.rfa.derivatives import FlutterDerivatives
from ersa.structure import (
    PLACEMENT_KEYS,
    ModalStructure,
    Placement,
    read_placement,
    read_structure,
)

GRAVITY = 9.81
"""Gravitational acceleration g [m/s²]; m_c e_c g = 3492 N m/m for the example."""

_MISSING = object()


def param(*, unit: str, check: str = "finite", default: Any = _MISSING, length: int | None = None,
          doc: str = "") -> Any:
    """A dataclass field that the TOML loader reads and checks.

    Parameters
    ----------
    unit : str
        SI unit of the value, shown in error messages and documentation.
    check : {"finite", "positive", "nonnegative", "bool"}
        Which values are allowed.
    default : optional
        Value used when the key is absent; without one the key is required.
    length : int, optional
        For vector values (tuples of floats), the required length.
    """
    metadata = {"unit": unit, "check": check, "length": length, "doc": doc}
    if default is _MISSING:
        return field(metadata=metadata)
    return field(default=default, metadata=metadata)


class TableReader:
    """Reads one TOML table, tracking the file and key path for error messages."""

    def __init__(self, data: Mapping[str, Any], source: str, path: str = "") -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(source, path, "must be a table")
        self.data = dict(data)
        self.source = source
        self.path = path
        self._used: set[str] = set()
        self.known: set[str] = set()
        """Every key the table may hold, where known in advance: then a missing key is
        reported after an unknown one (its likely misspelling)."""

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> ConfigError:
        return ConfigError(self.source, self.key(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self._used.add(name)
        if name not in self.data:
            if default is _MISSING:
                self._unknown_first()
                raise self.error(name, "is missing")
            return default
        return self.data[name]

    def number(self, name: str, check: str = "finite", default: Any = _MISSING) -> float:
        value = self.raw(name, default)
        if value is default and default is not _MISSING:
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise self.error(name, "is too large to be a number") from None
        _check_number(self, name, value, check)
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def string(self, name: str, choices: tuple[str, ...] | None = None,
               default: Any = _MISSING) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def names(self, name: str, default: Any = _MISSING) -> tuple[str, ...]:
        """A non-empty list of strings."""
        value = self.raw(name, default)
        if value is default and default is not _MISSING:
            return value
        if not isinstance(value, list) or not value or \
                not all(isinstance(v, str) for v in value):
            raise self.error(name, f"must be a non-empty list of names, got {value!r}")
        return tuple(value)

    def array(self, name: str, shape: tuple[int | None, ...], default: Any = _MISSING,
              check: str = "finite") -> np.ndarray:
        """A vector or matrix; ``None`` in ``shape`` accepts any positive length."""
        value = self.raw(name, default)
        if value is default and default is not _MISSING:
            return value
        _check_leaves(self, name, value)
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise self.error(name, "must be a list of numbers"
                             + (" (a list of rows)" if len(shape) == 2 else "")) from None
        expected = "x".join("N" if s is None else str(s) for s in shape)
        if array.ndim != len(shape) or any(s is not None and s != a
                                           for s, a in zip(shape, array.shape, strict=True)):
            got = "x".join(str(a) for a in array.shape) or "a scalar"
            raise self.error(name, f"must have shape {expected}, got {got}")
        if array.size == 0:
            raise self.error(name, "must not be empty")
        for value in array.flat:
            _check_number(self, name, float(value), check)
        return array

    def table(self, name: str, optional: bool = False) -> TableReader | None:
        self._used.add(name)
        if name not in self.data:
            if optional:
                return None
            self._unknown_first()
            raise self.error(name, "table is missing")
        return TableReader(self.data[name], self.source, self.key(name))

    def finish(self) -> None:
        """Raise on the first key that was not read: an unknown key is a typo."""
        for name in self.data:
            if name not in self._used:
                raise self.error(name, "unknown key" + self._suggestion(name))

    def _unknown_first(self) -> None:
        if self.known:
            for name in self.data:
                if name not in self.known and name not in self._used:
                    raise self.error(name, "unknown key" + self._suggestion(name))

    def _suggestion(self, name: str) -> str:
        close = difflib.get_close_matches(name, sorted(self.known | self._used), n=1)
        return f" (did you mean {close[0]}?)" if close else ""


def _check_leaves(reader: TableReader, name: str, value: Any, where: str = "") -> None:
    """Every entry of a (nested) list must be a number: not a boolean, string or table."""
    if isinstance(value, list):
        for i, item in enumerate(value):
            _check_leaves(reader, name, item, f"{where}[{i}]")
    elif isinstance(value, bool) or not isinstance(value, int | float):
        raise reader.error(name, f"entry {where or '(the value)'} must be a number, "
                                 f"got {value!r}")


def _check_number(reader: TableReader, name: str, value: float, check: str) -> None:
    if not math.isfinite(value):
        raise reader.error(name, f"must be finite, got {value}")
    if check == "positive" and value <= 0.0:
        raise reader.error(name, f"must be positive, got {value:g}")
    if check == "nonnegative" and value < 0.0:
        raise reader.error(name, f"must not be negative, got {value:g}")


def read_dataclass(cls: type, reader: TableReader, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """Read the fields of dataclass ``cls`` (declared with :func:`param`) from a table."""
    values: dict[str, Any] = {}
    hints = typing.get_type_hints(cls)
    reader.known |= {f.name for f in dataclasses.fields(cls) if "check" in f.metadata}
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init or "check" not in f.metadata:
            continue
        default = f.default if f.default is not dataclasses.MISSING else _MISSING
        check = f.metadata["check"]
        if check == "bool":
            values[f.name] = reader.boolean(f.name, default)
        elif check == "names":
            values[f.name] = reader.names(f.name, default)
        elif check == "matrix":
            array = reader.array(f.name, (None, None), default)
            values[f.name] = array if array is default else tuple(
                tuple(float(x) for x in row) for row in array)
        elif typing.get_origin(hints[f.name]) is tuple:
            array = reader.array(f.name, (f.metadata["length"],), default)
            values[f.name] = tuple(float(x) for x in array) if array is not default else default
        else:
            values[f.name] = reader.number(f.name, check, default)
    return values


# --------------------------------------------------------------------------- registry
_DAMPERS: dict[str, type] = {}
_CONTROLLERS: dict[str, type] = {}


def register_damper(type_name: str, cls: type) -> type:
    """Make ``type = "type_name"`` in a ``[dampers.*]`` table build ``cls``.

    ``cls`` is a frozen dataclass deriving from :class:`ersa.dampers.Damper`, with its
    parameters declared by :func:`param` and an optional ``controller`` field.
    """
    _DAMPERS[type_name] = cls
    return cls


def register_controller(type_name: str, cls: type) -> type:
    """Make ``type = "type_name"`` in a ``controller`` table build the dataclass ``cls``."""
    _CONTROLLERS[type_name] = cls
    return cls


def damper_types() -> dict[str, type]:
    """The registered damper types, by their TOML ``type`` name."""
    return dict(_DAMPERS)


def controller_types() -> dict[str, type]:
    """The registered controller types, by their TOML ``type`` name."""
    return dict(_CONTROLLERS)


_BASES: dict[str, type] = {"damper": object}


def set_damper_base(cls: type) -> None:
    """Declare the base class every damper derives from (called by :mod:`ersa.dampers`,
    so that this description layer need not import it)."""
    _BASES["damper"] = cls


@dataclass(frozen=True)
class Plugins:
    """The ``[plugins]`` table: names of user code that ``type = "NAME:Class"`` may use.

    Each value is a ``.py`` file (relative to the description file) or a module name.
    Nothing is imported until a damper or controller that needs it is built.
    """

    modules: Mapping[str, str] = field(default_factory=dict)
    base: str = "."
    source: str = "<config>"

    def load(self, name: str, where: TableReader) -> Any:
        """Import plugin ``name`` (once per process), its stdout sent to stderr (file
        descriptor 1 included: :func:`ersa.io.stdout_to_stderr`)."""
        from ersa.io import stdout_to_stderr

        spec = self.modules[name]
        key = f"plugins.{name}"
        if spec.endswith(".py"):
            path = Path(spec) if Path(spec).is_absolute() else Path(self.base) / spec
            if not path.is_file():
                raise ConfigError(self.source, key, f"file {str(path)!r} does not exist")
            path = path.resolve()
            module_name = "ersa_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
        else:
            path, module_name = None, spec
        if module_name in sys.modules:
            return sys.modules[module_name]
        try:
            with stdout_to_stderr():  # keep --json output clean, os.write(1, ...) too
                if path is None:
                    return importlib.import_module(spec)
                loader_spec = importlib.util.spec_from_file_location(module_name, path)
                module = importlib.util.module_from_spec(loader_spec)
                sys.modules[module_name] = module  # dataclasses look their module up
                try:
                    loader_spec.loader.exec_module(module)
                except BaseException:
                    del sys.modules[module_name]
                    raise
                return module
        except (KeyboardInterrupt, Terminated):  # a signal, not the plugin's failure
            raise
        except BaseException as exc:  # SyntaxError, SystemExit, anything the code raises
            detail = " ".join(str(exc).split()) or "no message"
            raise ConfigError(self.source, key, f"importing {spec!r} failed "
                                                f"({type(exc).__name__}: {detail})") from None


def _read_plugins(reader: TableReader | None, source: str) -> Plugins:
    if reader is None:
        return Plugins(source=source)
    modules = {}
    for name in list(reader.data):
        if not name.isidentifier():
            raise reader.error(name, "a plugin name must be a Python identifier")
        value = reader.string(name)
        if not value.endswith(".py") and not all(p.isidentifier() for p in value.split(".")):
            raise reader.error(name, f"must be a .py file or a module name, got {value!r}")
        modules[name] = value
    reader.finish()
    return Plugins(modules, str(Path(reader.source).parent), reader.source)


def _plugin_name(type_name: Any) -> str | None:
    return type_name.partition(":")[0] if isinstance(type_name, str) and ":" in type_name \
        else None


def _check_plugin_type(reader: TableReader, what: str, plugins: Plugins) -> tuple[str, str]:
    """``type = "PLUGIN:Class"`` well formed, with PLUGIN declared (nothing is imported)."""
    type_name = reader.string("type")
    module_name, _, attr = type_name.partition(":")
    if not module_name.isidentifier() or not attr.isidentifier():
        raise reader.error("type", f"must be a registered {what} type or 'PLUGIN:Class', "
                                   f"got {type_name!r}")
    if module_name not in plugins.modules:
        raise reader.error("type", f"{module_name!r} is not a declared plugin: add "
                                   f'[plugins] {module_name} = "FILE.py" (this runs its code)')
    return module_name, attr


def _lookup(registry: dict[str, type], reader: TableReader, what: str,
            plugins: Plugins) -> type:
    type_name = reader.string("type")
    if type_name in registry:
        return registry[type_name]
    if ":" not in type_name:
        known = ", ".join(sorted(registry)) or "none registered"
        close = difflib.get_close_matches(type_name, sorted(registry), n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise reader.error("type", f"unknown {what} type {type_name!r} (known: {known}){hint}")
    module_name, attr = _check_plugin_type(reader, what, plugins)
    cls = getattr(plugins.load(module_name, reader), attr, None)
    base = _BASES["damper"] if what == "damper" else None
    if cls is None:
        raise reader.error("type", f"plugin {module_name!r} has no {attr!r}")
    if what == "damper":
        good = isinstance(cls, type) and issubclass(cls, base) and dataclasses.is_dataclass(cls)
        need = f"a dataclass deriving from {base.__name__}"
    else:
        good = isinstance(cls, type) and cls in registry.values()
        need = "a controller dataclass registered with register_controller"
    if not good:
        raise reader.error("type", f"{type_name!r} is not {need}")
    return cls


def read_controller(reader: TableReader, plugins: Plugins | None = None) -> Any:
    """Build a controller description from a ``controller`` table."""
    plugins = plugins or Plugins()
    cls = _lookup(_CONTROLLERS, reader, "controller", plugins)
    # a controller with sub-tables (nmpc: weights, fallback) reads its own table
    controller = cls.from_table(reader, plugins) if hasattr(cls, "from_table") else \
        cls(**read_dataclass(cls, reader))
    problem = controller.validate() if hasattr(controller, "validate") else None
    if problem:
        raise reader.error(*problem)
    reader.finish()
    return controller


def read_damper(reader: TableReader, name: str, plugins: Plugins | None = None) -> Any:
    """Build a damper description from a ``[dampers.NAME]`` table."""
    plugins = plugins or Plugins()
    cls = _lookup(_DAMPERS, reader, "damper", plugins)
    reader.known.update(("controller", "actuator"))
    values = read_dataclass(cls, reader, skip=("name", "controller", "actuator"))
    actuator_table = reader.table("actuator", optional=True)
    if actuator_table is not None:  # docs/actuators.md
        if "actuator" not in {f.name for f in dataclasses.fields(cls)}:
            raise reader.error("actuator", f"a {reader.string('type')} damper takes no "
                                           "actuator")
        from ersa.actuator import read_actuator

        values["actuator"] = read_actuator(actuator_table, len(getattr(cls, "inputs", ())),
                                           getattr(cls, "coordinates", ()))
    controller_table = reader.table("controller", optional=True)
    controller = None if controller_table is None else read_controller(controller_table,
                                                                       plugins)
    if controller is not None and hasattr(cls, "controller_problem"):
        problem = cls.controller_problem(controller)  # the damper knows its inputs
        if problem:
            raise controller_table.error(*problem)
    reader.finish()
    return cls(name=name, controller=controller, **values)


class Dampers(Mapping):
    """The dampers of a description by name; one that needs a plugin is built (and its
    plugin imported) only when it is looked up."""

    def __init__(self, built: Mapping[str, Any], pending: Mapping[str, Mapping[str, Any]],
                 plugins: Plugins, source: str) -> None:
        self._built = dict(built)
        self._pending = dict(pending)
        self._order = [*built, *pending]
        self._plugins = plugins
        self._source = source

    def __getitem__(self, name: str) -> Any:
        if name not in self._built:
            if name not in self._pending:
                raise KeyError(name)
            reader = TableReader(self._pending[name], self._source, f"dampers.{name}")
            self._built[name] = read_damper(reader, name, self._plugins)
            del self._pending[name]
        return self._built[name]

    def __iter__(self):
        return iter(self._order)

    def __len__(self) -> int:
        return len(self._order)

    def __repr__(self) -> str:
        return f"Dampers({self._order})"


def _read_dampers(reader: TableReader | None, plugins: Plugins,
                  structure: ModalStructure | None = None,
                  placements: dict[str, Placement] | None = None) -> Dampers:
    """The ``[dampers]`` tables; a span model's placement keys (docs/span.md) go into
    ``placements`` by damper name."""
    built: dict[str, Any] = {}
    pending: dict[str, Mapping[str, Any]] = {}
    if reader is None:
        return Dampers(built, pending, plugins, plugins.source)
    for name in list(reader.data):
        if name == "none":
            raise reader.error(name, "'none' is reserved for the bare deck")
        table = reader.table(name)
        placement = read_placement(table, structure)
        if placement is not None and placements is not None:
            placements[name] = placement
        table.data = {k: v for k, v in table.data.items() if k not in PLACEMENT_KEYS}
        controller = table.data.get("controller")
        uses = {_plugin_name(table.data.get("type")),
                _plugin_name(controller.get("type")) if isinstance(controller, Mapping)
                else None} - {None}
        if not uses:
            built[name] = read_damper(table, name, plugins)
            continue
        # checked now; imported only when the damper is selected
        if _plugin_name(table.data.get("type")) is not None:
            _check_plugin_type(table, "damper", plugins)
        if isinstance(controller, Mapping) and _plugin_name(controller.get("type")):
            _check_plugin_type(TableReader(controller, table.source, table.key("controller")),
                               "controller", plugins)
        pending[name] = table.data
    reader.finish()
    return Dampers(built, pending, plugins, reader.source)


# --------------------------------------------------------------------------- section
@dataclass(frozen=True)
class Section:
    """Structural properties of the deck section, per unit length.

    Frequencies are those of the bare deck, so k_h = m (2π f_h)² and k_α = I (2π f_α)².
    The inertia I is about the axis of rotation; ``static_unbalance`` S = m x_α couples
    h and α when the centre of mass lies a distance x_α downstream of that axis.
    """

    mass: float = param(unit="kg/m", check="positive")
    inertia: float = param(unit="kg m^2/m", check="positive")
    half_width: float = param(unit="m", check="positive", doc="b, half the deck width")
    frequency_vertical: float = param(unit="Hz", check="positive")
    frequency_torsional: float = param(unit="Hz", check="positive")
    damping_ratio_vertical: float = param(unit="-", check="nonnegative", default=0.0)
    damping_ratio_torsional: float = param(unit="-", check="nonnegative", default=0.0)
    static_unbalance: float = param(unit="kg m/m", default=0.0,
                                    doc="S = m x_a, centre of mass x_a downstream of the axis")

    @property
    def stiffness_vertical(self) -> float:
        """k_h [N/m²]."""
        return self.mass * (2 * math.pi * self.frequency_vertical) ** 2

    @property
    def stiffness_torsional(self) -> float:
        """k_α [N m/rad/m]."""
        return self.inertia * (2 * math.pi * self.frequency_torsional) ** 2

    @property
    def damping_vertical(self) -> float:
        """c_h = 2 ζ_h √(k_h m) [N s/m²]."""
        return 2 * self.damping_ratio_vertical * math.sqrt(self.stiffness_vertical * self.mass)

    @property
    def damping_torsional(self) -> float:
        """c_α = 2 ζ_α √(k_α I) [N m s/rad/m]."""
        return 2 * self.damping_ratio_torsional * math.sqrt(
            self.stiffness_torsional * self.inertia)


_MODAL_SKIP = ("frequency_vertical", "frequency_torsional", "damping_ratio_vertical",
               "damping_ratio_torsional", "stiffness_vertical", "stiffness_torsional")


def _read_section(reader: TableReader, structure: ModalStructure | None = None) -> Section:
    if structure is not None:
        return _read_cross_section(reader, structure)
    reader.known |= {"stiffness_vertical", "stiffness_torsional"}
    values = read_dataclass(Section, reader, skip=("frequency_vertical", "frequency_torsional"))
    for mode, inertia in (("vertical", values["mass"]), ("torsional", values["inertia"])):
        freq, stiff = f"frequency_{mode}", f"stiffness_{mode}"
        if reader.has(freq) and reader.has(stiff):
            raise reader.error(stiff, f"give either {freq} or {stiff}, not both")
        if reader.has(stiff):
            k = reader.number(stiff, "positive")
            values[freq] = math.sqrt(k / inertia) / (2 * math.pi)
        else:
            values[freq] = reader.number(freq, "positive")
    reader.finish()
    unbalance, coupled = values["static_unbalance"], values["mass"] * values["inertia"]
    if unbalance**2 >= coupled:  # the mass matrix [[m, S], [S, I]] must be positive definite
        raise reader.error("static_unbalance", f"S^2 = {unbalance**2:.4g} must be less than "
                                               f"mass x inertia = {coupled:.4g}")
    return Section(**values)


def _read_cross_section(reader: TableReader, structure: ModalStructure) -> Section:
    """With a modal structure the section holds only the cross-section; its frequencies
    and damping become those of the first vertical and the first torsional mode, for the
    dampers whose laws are normalised by them (ERA's τ, docs/span.md). Its mass and
    inertia may be left out when the mode-shape file has them per station (their mean)."""
    for name in _MODAL_SKIP:
        if reader.has(name):
            raise reader.error(name, "the modes of [structure] give the frequencies and "
                                     "damping of a span model: remove it")
    skip = _MODAL_SKIP
    given = {}
    for name, per_station in (("mass", structure.mass), ("inertia", structure.inertia)):
        if per_station is not None and not reader.has(name):  # the span's mean
            given[name] = float(structure.weights @ per_station) / structure.span
            skip = skip + (name,)
    values = read_dataclass(Section, reader, skip=skip) | given
    reader.finish()
    lowest = min(structure.modes, key=lambda m: m.frequency)
    picked = {}
    for component, key in (("h", "vertical"), ("alpha", "torsional")):
        j = structure.dominant(component)
        mode = lowest if j is None else structure.modes[j]
        picked[f"frequency_{key}"] = mode.frequency
        picked[f"damping_ratio_{key}"] = mode.damping_ratio
    return Section(**values, **picked)


@dataclass(frozen=True)
class Air:
    """Properties of the air."""

    density: float = param(unit="kg/m^3", check="positive", default=1.25)


@dataclass(frozen=True)
class StaticCoefficients:
    """Standard B-based static coefficients, for buffeting (Eq. 21).

    Either linear in α (value + slope · α, slopes per rad) or tabulated against α
    (``alpha_table`` [rad] with ``lift_table`` and ``moment_table``, interpolated linearly
    and extrapolated with the end slopes). The paper's Eq. (21) uses coefficients divided
    by π (docs/theory.md §8); :meth:`paper_lift` and :meth:`paper_moment` give those, at numeric
    α (CasADi expressions: :func:`ersa.models.aero.static_coefficients`).
    """

    drag: float = param(unit="-", default=0.0)
    drag_slope: float = param(unit="1/rad", default=0.0, doc="for the quasi-steady forces")
    lift: float = param(unit="-", default=0.0)
    lift_slope: float = param(unit="1/rad", default=0.0)
    moment: float = param(unit="-", default=0.0)
    moment_slope: float = param(unit="1/rad", default=0.0)
    alpha_table: tuple[float, ...] | None = None
    lift_table: tuple[float, ...] | None = None
    moment_table: tuple[float, ...] | None = None

    @property
    def tabulated(self) -> bool:
        return self.alpha_table is not None

    def _coefficient(self, alpha: Any, value: float, slope: float,
                     table: tuple[float, ...] | None) -> Any:
        if table is None:
            return value + slope * alpha
        # Numbers only; the CasADi form of a table is ersa.models.aero's.
        a, c = np.asarray(self.alpha_table), np.asarray(table)
        x = np.asarray(alpha, dtype=float)
        inside = np.interp(x, a, c)
        low = c[0] + (c[1] - c[0]) / (a[1] - a[0]) * (x - a[0])
        high = c[-1] + (c[-1] - c[-2]) / (a[-1] - a[-2]) * (x - a[-1])
        return np.where(x < a[0], low, np.where(x > a[-1], high, inside))

    def paper_lift(self, alpha: Any) -> Any:
        """C_L(α) in the π-normalisation of Eq. (21)."""
        return self._coefficient(alpha, self.lift, self.lift_slope, self.lift_table) / math.pi

    def paper_moment(self, alpha: Any) -> Any:
        """C_M(α) in the π-normalisation of Eq. (21)."""
        return self._coefficient(alpha, self.moment, self.moment_slope,
                                 self.moment_table) / math.pi


def _read_static(reader: TableReader) -> StaticCoefficients:
    if not reader.has("alpha"):
        static = StaticCoefficients(**read_dataclass(StaticCoefficients, reader))
        reader.finish()
        return static
    alpha = reader.array("alpha", (None,))
    if alpha.size < 2 or np.any(np.diff(alpha) <= 0):
        raise reader.error("alpha", "must hold at least two angles, strictly increasing")
    tables = {}
    for name in ("lift", "moment"):
        values = reader.array(name, (alpha.size,))
        tables[name] = tuple(float(v) for v in values)
    for name in ("lift_slope", "moment_slope"):
        if reader.has(name):
            raise reader.error(name, "a tabulated coefficient takes no slope")
    static = StaticCoefficients(drag=reader.number("drag", default=0.0),
                                alpha_table=tuple(float(a) for a in alpha),
                                lift_table=tables["lift"], moment_table=tables["moment"])
    reader.finish()
    return static


@dataclass(frozen=True, eq=False)
class TheodorsenAero:
    """``[aero] model = "theodorsen"``: Theodorsen's flat plate, fitted by an RFA of
    ``lags`` lag states when a time-domain model is needed; ``fit`` holds the fit's
    other options (the ``[aero]`` keys of :func:`_read_fit_options`)."""

    lags: int = 2
    method: str = "minimum-state"
    pitch_axis: float = 0.0
    fit: FitConstraints = field(default_factory=FitConstraints)

    def derivatives(self) -> FlutterDerivatives:
        from ersa.rfa.theodorsen import flat_plate_derivatives

        return flat_plate_derivatives(pitch_axis=self.pitch_axis)

    def transfer(self, k: float) -> np.ndarray:
        """Q(k) of the plate in closed form at any k ≥ 0, shape (2, 2) (no table)."""
        from ersa.rfa.theodorsen import flat_plate_transfer

        return flat_plate_transfer(k, self.pitch_axis)

    def steady_state(self) -> np.ndarray:
        """Q(0) of the plate (C(0) = 1): [[0, −2], [0, 1 + 2a]], its static stiffness.

        The fit prescribes it as A0, so the RFA's static limit, and with it the speed of
        static divergence, is exact however far below the sampled k it lies
        (docs/theory.md §6).
        """
        return np.array([[0.0, -2.0], [0.0, 1.0 + 2.0 * self.pitch_axis]])


@dataclass(frozen=True, eq=False)
class DerivativeAero:
    """``[aero] model = "derivatives"``: measured derivatives from a CSV file, fitted
    (and cached) by an RFA of ``lags`` lag states when a time-domain model is needed;
    ``fit`` holds the fit's other options (the ``[aero]`` keys of
    :func:`_read_fit_options`)."""

    data: FlutterDerivatives
    path: str
    lags: int = 2
    method: str = "minimum-state"
    fit: FitConstraints = field(default_factory=FitConstraints)
    lags_given: bool = False
    """``[aero] lags`` was given: only that number of lags is tried
    (:func:`ersa.aero_model`)."""
    accept_fit: bool = False
    """``[aero] accept_fit = true``: a fit that fails the checks of :func:`ersa.aero_model`
    is used anyway for time-domain and design work (with a warning on every run)."""
    fitted: RationalFunctionApproximation | None = None
    """The checked RFA of :func:`ersa.aero_model`, once resolved (not read from a file)."""

    def derivatives(self) -> FlutterDerivatives:
        return self.data

    def transfer(self, k: float) -> np.ndarray:
        """Q(k) interpolated in the data (and extrapolated by its policy), shape (2, 2)."""
        return self.data.transfer(k)


@dataclass(frozen=True, eq=False)
class QuasiSteadyAero:
    """``[aero] model = "quasi-steady"``: the self-excited forces from the static
    coefficients of ``[aero.static]`` at α_eff = α + (ḣ + m_θ B α̇)/U, with the lateral
    motion's terms (docs/span.md); exact without lag states."""

    static: StaticCoefficients
    rotation_lever: float = 0.25

    @property
    def coefficients(self):
        """The :class:`~ersa.rfa.quasisteady.QuasiSteadyCoefficients` at α = 0."""
        from ersa.rfa.quasisteady import QuasiSteadyCoefficients

        s, d = self.static, 1e-6
        lift = float(s.paper_lift(0.0)) * math.pi
        moment = float(s.paper_moment(0.0)) * math.pi
        lift_slope = float(s.paper_lift(d) - s.paper_lift(-d)) * math.pi / (2 * d)
        moment_slope = float(s.paper_moment(d) - s.paper_moment(-d)) * math.pi / (2 * d)
        return QuasiSteadyCoefficients(lift, lift_slope, moment, moment_slope, s.drag,
                                       s.drag_slope, self.rotation_lever)

    def derivatives(self) -> FlutterDerivatives:
        """Scanlan's derivatives (lateral ones included) on V* = π/k from 0.5 to 100."""
        K = 2 * math.pi / np.geomspace(100.0, 0.5, 80)
        return FlutterDerivatives.from_scanlan(K, "quasi-steady",
                                               **self.coefficients.scanlan(K))

    def transfer(self, k: float) -> np.ndarray:
        """Q(k) in closed form, shape (2, 2)."""
        return self.coefficients.transfer(k)

    def rfa(self) -> RationalFunctionApproximation:
        """The exact RFA (A0, A1; no lag)."""
        return self.coefficients.rfa()


AeroModel = RationalFunctionApproximation | TheodorsenAero | DerivativeAero | QuasiSteadyAero

_FIT_METHODS = ("minimum-state", "roger")


def read_rfa_table(reader: TableReader) -> RationalFunctionApproximation:
    """The matrices of an ``[aero] model = "rfa"`` table (Eq. 25 for the example)."""
    lags = reader.array("R", (None,), check="positive")
    n = lags.size
    matrices = {name: reader.array(name, shape) for name, shape in
                (("A0", (2, 2)), ("A1", (2, 2)), ("A2", (2, 2)), ("D", (2, n)), ("E", (n, 2)))}
    return RationalFunctionApproximation(lags=lags, source=reader.source, **matrices)



def _read_lag_count(reader: TableReader) -> int:
    lags = reader.number("lags", "positive", default=2.0)
    if lags != int(lags) or lags > MAX_LAGS:
        raise reader.error("lags", f"must be a whole number from 1 to {MAX_LAGS}, got {lags:g}")
    return int(lags)


def _read_fit_options(reader: TableReader) -> FitConstraints:
    """The fit's keys of ``[aero]``: ``mass_term`` (false: A2 = 0), ``mass_margin`` (the
    share of the section's mass the aerodynamic mass must leave), ``weight_range``
    ([k_lo, k_hi] in k = ωb/U) with ``weight``, ``lag_bounds`` ([R_lo, R_hi])."""
    default = FitConstraints()
    margin = reader.number("mass_margin", "nonnegative", default.mass_margin)
    if margin >= 1.0:
        raise reader.error("mass_margin", f"must be below 1, got {margin:g}")
    ranges = {}
    for name in ("weight_range", "lag_bounds"):
        value = reader.array(name, (2,), None, check="nonnegative")
        if value is not None and not value[0] < value[1]:
            raise reader.error(name, f"must be [lo, hi] with lo < hi, got {value.tolist()}")
        ranges[name] = None if value is None else (float(value[0]), float(value[1]))
    if ranges["lag_bounds"] is not None and ranges["lag_bounds"][0] <= 0:
        raise reader.error("lag_bounds", "must be positive")
    return FitConstraints(no_mass_term=not reader.boolean("mass_term", True),
                          mass_margin=margin, weight=reader.number("weight", "positive",
                                                                   default.weight),
                          **ranges)


def _read_aero(reader: TableReader) -> tuple[AeroModel, StaticCoefficients | None]:
    model = reader.string("model", choices=("rfa", "theodorsen", "derivatives",
                                            "quasi-steady"))
    aero: AeroModel
    if model == "rfa":
        aero = read_rfa_table(reader)
    elif model == "quasi-steady":
        static_reader = reader.table("static", optional=True)
        if static_reader is None:
            raise reader.error("static", 'table is missing: model = "quasi-steady" takes '
                                         "its forces from the static coefficients")
        lever = reader.number("rotation_lever", default=0.25)
        static = _read_static(static_reader)
        reader.finish()
        return QuasiSteadyAero(static, lever), static
    elif model == "theodorsen":
        aero = TheodorsenAero(_read_lag_count(reader),
                              reader.string("method", _FIT_METHODS, "minimum-state"),
                              reader.number("pitch_axis", default=0.0),
                              _read_fit_options(reader))
    else:
        from ersa.rfa.derivatives import (
            DEFAULT_EXTRAPOLATION,
            EXTRAPOLATIONS,
            read_derivatives,
            unknowns_per_element,
        )

        given = reader.raw("derivatives")
        names = [given] if isinstance(given, str) else given
        if not isinstance(names, list) or not names or \
                not all(isinstance(n, str) for n in names):
            raise reader.error("derivatives", f"must be a file name or a list of them (one "
                                              f"per group of columns), got {given!r}")
        paths = []
        for i, name in enumerate(names):
            relative = Path(name)
            path = relative if relative.is_absolute() else Path(reader.source).parent / relative
            key = "derivatives" if isinstance(given, str) else f"derivatives[{i}]"
            if not path.exists():
                raise reader.error(key, f"file {str(path)!r} does not exist")
            if not path.is_file():
                raise reader.error(key, f"{str(path)!r} is not a regular file")
            paths.append(path)
        lags = _read_lag_count(reader)
        method = reader.string("method", _FIT_METHODS, "minimum-state")
        extrapolation = _read_extrapolation(reader, EXTRAPOLATIONS, DEFAULT_EXTRAPOLATION)
        data = read_derivatives(paths, min_points=unknowns_per_element(method, lags),
                                extrapolation=extrapolation)
        aero = DerivativeAero(data, " + ".join(map(str, paths)), lags, method,
                              _read_fit_options(reader), lags_given=reader.has("lags"),
                              accept_fit=reader.boolean("accept_fit", False))
    static_reader = reader.table("static", optional=True)
    static = None
    if static_reader is not None:
        static = _read_static(static_reader)
    reader.finish()
    return aero, static


def _read_extrapolation(reader: TableReader, policies: tuple[str, ...], default: str
                        ) -> str | dict[str, str]:
    """``[aero] extrapolation``: a policy name, or a table of policies per derivative,
    ``{default = "quasi-steady", notation = "scanlan", H4 = "hold", h3 = "hold"}``
    (docs/derivatives.md)."""
    from ersa.rfa.derivatives import split_policies

    if not reader.has("extrapolation") or isinstance(reader.data["extrapolation"], str):
        return reader.string("extrapolation", policies, default)
    table = reader.table("extrapolation")
    for name in table.data:
        choices = ("scanlan", "polimi") if name == "notation" else policies
        table.string(name, choices)
        try:
            split_policies({name: table.data[name]} if name != "notation" else
                           {"notation": table.data[name]}, {})
        except ValueError as exc:
            raise table.error(name, str(exc)) from None
    table.finish()
    return dict(table.data)


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class Config:
    """A whole description: deck section, air, aerodynamics and dampers.

    Load one with :func:`load_config`. ``paper_example`` (top-level key, default false)
    says the description is the paper's worked example: only then are results compared
    with the paper's (:mod:`ersa.paper`).
    """

    section: Section
    air: Air
    aero: AeroModel
    static_coefficients: StaticCoefficients | None = None
    dampers: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<config>"
    paper_example: bool = False
    structure: ModalStructure | None = None
    """``[structure] model = "modal"``: the span's modes (docs/span.md); None is the section."""
    placements: Mapping[str, Placement] = field(default_factory=dict)
    """Where each damper of a span model sits, by damper name (absent: the whole span)."""

    def placement(self, damper: Any) -> Placement:
        """The placement of a damper (by name or description): distributed over the whole
        span unless its table says otherwise."""
        name = damper if isinstance(damper, str) else getattr(damper, "name", None)
        return self.placements.get(name, Placement())

    def resolve_damper(self, damper: Any, *, default: bool = False) -> Any:
        """A damper given by name (see :meth:`damper`) or as a description; ``None`` is the
        bare deck, or with ``default`` the file's only damper."""
        if isinstance(damper, str) or (damper is None and default):
            return self.damper(damper)
        return damper

    def damper(self, name: str | None = None) -> Any:
        """The damper called ``name``; ``"none"`` gives ``None`` (the bare deck).

        Without a name, the only damper of the file is returned (``None`` if there is
        none); a file with several dampers needs a name.
        """
        if name == "none":
            return None
        if name is None:
            if len(self.dampers) > 1:
                error = ConfigError(self.source, "dampers", f"several dampers "
                                    f"({', '.join(self.dampers)}): choose one by name")
                error.parameter = "damper"
                raise error
            return next(iter(self.dampers.values()), None)
        if name not in self.dampers:
            known = ", ".join(list(self.dampers) + ["none"])
            raise ConfigError(self.source, "dampers", f"no damper {name!r} (known: {known})")
        return self.dampers[name]


def parse_config(data: Mapping[str, Any], source: str = "<config>") -> Config:
    """Build a :class:`Config` from an already parsed TOML document."""
    root = TableReader(data, source)
    root.known |= {"section", "air", "aero", "dampers", "plugins", "paper_example",
                   "structure"}
    paper_example = root.boolean("paper_example", False)
    structure_reader = root.table("structure", optional=True)
    structure = None if structure_reader is None else read_structure(structure_reader)
    section = _read_section(root.table("section"), structure)
    air_reader = root.table("air", optional=True)
    air = Air() if air_reader is None else Air(**read_dataclass(Air, air_reader))
    if air_reader is not None:
        air_reader.finish()
    aero, static = _read_aero(root.table("aero"))
    plugins = _read_plugins(root.table("plugins", optional=True), source)
    placements: dict[str, Placement] = {}
    dampers = _read_dampers(root.table("dampers", optional=True), plugins, structure,
                            placements)
    root.finish()
    return Config(section, air, aero, static, dampers, source, paper_example, structure,
                  placements)


def load_config(path: str | Path) -> Config:
    """Read and check a TOML description file.

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path())
    >>> config.section.mass
    17800.0
    """
    path = Path(path)
    return parse_config(read_toml(path), str(path))


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file parsed, through the bounded reader :func:`ersa.io.read_text`."""
    from ersa.io import read_text

    text = read_text(path)
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(str(path), "", "not valid TOML (nested too deeply)") from None
    except ValueError as exc:  # TOMLDecodeError, and e.g. an integer of 5000 digits
        detail = " ".join(str(exc).split())[:200]
        raise ConfigError(str(path), "", f"not valid TOML ({detail})") from None


def load_controller(path: str | Path) -> Any:
    """Read the ``[controller]`` table of a TOML file (as written by ``design-lmi --out``)."""
    root = TableReader(read_toml(path), str(path))
    plugins = _read_plugins(root.table("plugins", optional=True), str(path))
    controller = read_controller(root.table("controller"), plugins)
    root.finish()
    return controller


FILE_ROLES = {"structure.mode_shapes": "the mode-shape file",
              "aero.derivatives": "the derivative file"}
"""What the files a description names are, for messages (others: "the file of KEY")."""


def referenced_files(path: str | Path) -> dict[str, Path]:
    """The files a TOML description (or controller file) names, by their role: every
    string value that is a file relative to the description's folder (or absolute), e.g.
    ``structure.mode_shapes``, ``aero.derivatives`` and ``.py`` plugins, and the source of
    a plugin given as a top-level module name. Nothing is imported or fully checked: a
    file that cannot be read or parsed names nothing (its loader reports why).

    Examples
    --------
    >>> import ersa
    >>> from ersa.config import referenced_files
    >>> sorted(p.name for p in referenced_files(ersa.example_path("great_belt_span.toml"))
    ...        .values())
    ['great_belt_span_modes.csv']
    """
    from ersa.errors import ErsaError

    try:
        document = read_toml(path)
    except ErsaError:
        return {}
    base = Path(path).parent
    found: dict[str, Path] = {}

    def visit(node: Any, key: str) -> None:
        if isinstance(node, Mapping):
            for name, value in node.items():
                visit(value, f"{key}.{name}" if key else str(name))
        elif isinstance(node, list):
            for i, value in enumerate(node):
                visit(value, f"{key}[{i}]")
        elif isinstance(node, str) and node and "\x00" not in node:
            candidate = Path(node) if Path(node).is_absolute() else base / node
            if key.startswith("plugins.") and node.isidentifier():
                candidate = _module_source(node) or candidate
            with contextlib.suppress(OSError, ValueError):
                if candidate.is_file():
                    role = FILE_ROLES.get(key) or (
                        f"the plugin {key[len('plugins.'):]!r}" if key.startswith("plugins.")
                        else f"the file of {key}")
                    found[f"{role} of {path}"] = candidate
    visit(document, "")
    return found


def _module_source(name: str) -> Path | None:
    """The source file of top-level module ``name``, found without importing it."""
    with contextlib.suppress(ImportError, ValueError, AttributeError):
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin and spec.origin.endswith(".py"):
            return Path(spec.origin)
    return None
