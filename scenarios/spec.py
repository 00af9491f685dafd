"""Scenario files: the YAML format, its schema, and validation that names the file and the field.

A scenario is one apartment (one episode): a pre-exploration phase, then queries, each with a
target that scoring checks against ground truth, and scripted events that move, remove or add
objects at named moments. The schema is the dataclasses below; `docs/scenarios.md` shows it with
examples. Unknown fields are errors, so a typo never silently falls back to a default.
"""
from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import yaml

from scenarios.errors import ScenarioError


@dataclass(frozen=True)
class WorldSpec:
    seed: int = 0
    template: str = "two_room"
    n_objects: int = 32


@dataclass(frozen=True)
class ExploreSpec:
    mode: Literal["autonomous", "waypoints", "none"] = "autonomous"
    waypoints: tuple[tuple[float, float], ...] = ()
    # 8 simulated minutes covers an 80 m^2 apartment (navigation's acceptance figure).
    time_limit_s: float = 480.0


@dataclass(frozen=True)
class Target:
    """What counts as found: any instance of a category (ObjectNav), or one object id.

    `also` lists further categories that count, for a text that names several of them ("ball" when
    the flat holds a tennis ball and a soccer ball): the runner refuses such a query without them.
    """

    category: str | None = None
    object: str | None = None
    also: tuple[str, ...] = ()


@dataclass(frozen=True)
class ImageRef:
    """A reference image of an asset, rendered from the asset library (not from the apartment)."""

    category: str
    variant: str | None = None
    seed: int = 0


@dataclass(frozen=True)
class QuerySpec:
    text: str | None = None
    image: ImageRef | None = None
    target: Target = field(default_factory=Target)
    kind: str = "name"  # free label for reporting: name, colour, synonym, paraphrase, image
    time_limit_s: float = 240.0


@dataclass(frozen=True)
class EventSpec:
    action: Literal["move", "remove", "add"]
    # When: "after_exploration", or before query N, or `after_s` seconds into query N.
    at: Literal["after_exploration", "before_query", "during_query"] = "after_exploration"
    query: int | None = None
    after_s: float = 0.0
    object: str | None = None  # move / remove
    to_support: str | None = None  # move (None: chosen by seed)
    category: str | None = None  # add
    variant: str | None = None
    support: str | None = None
    seed: int = 0


@dataclass(frozen=True)
class Tolerances:
    goal_to_target_m: float = 0.5  # the 3D goal within this of the target's AABB
    robot_to_target_m: float = 1.5  # and the robot stopped within this of it


@dataclass(frozen=True)
class Scenario:
    name: str
    world: WorldSpec = field(default_factory=WorldSpec)
    explore: ExploreSpec = field(default_factory=ExploreSpec)
    queries: tuple[QuerySpec, ...] = ()
    events: tuple[EventSpec, ...] = ()
    tolerances: Tolerances = field(default_factory=Tolerances)
    falh_preset: str = "default"
    robot_preset: str = "default"
    source: str = "<memory>"  # the file it came from, for error messages

    def events_at(self, at: str, query: int | None = None) -> list[EventSpec]:
        return [e for e in self.events if e.at == at and (query is None or e.query == query)]


# --------------------------------------------------------------------------------------------
# A small strict loader: dataclass fields are the schema.

def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ScenarioError as exc:
                errors.append(str(exc))
        raise ScenarioError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ScenarioError(f"{where}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected text, got {value!r}")
        return value
    raise ScenarioError(f"{where}: unsupported field type {_type_name(tp)}")


def from_dict(cls: type, data: Any, where: str) -> Any:
    """Build dataclass `cls` from a mapping; unknown or ill-typed fields name their path."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ScenarioError(f"{where}: unknown field {unknown[0]!r}; valid: {sorted(names - {'source'})}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ScenarioError(f"{where}: missing required field {f.name!r}")
            continue
        kwargs[f.name] = _convert(data[f.name], hints[f.name], f"{where}.{f.name}" if where else f.name)
    return cls(**kwargs)


def _check_semantics(s: Scenario, where: str) -> None:
    """Rules the types cannot say: one query form, one target form, events that make sense."""
    from robot_sim.errors import SimError
    from robot_sim.world import TEMPLATES
    from robot_sim.world import assets

    if s.world.template not in TEMPLATES:
        raise ScenarioError(f"{where}: world.template: unknown template {s.world.template!r}; valid: {sorted(TEMPLATES)}")
    if s.world.seed < 0:
        raise ScenarioError(f"{where}: world.seed: must be >= 0")
    if s.explore.mode == "waypoints" and not s.explore.waypoints:
        raise ScenarioError(f"{where}: explore.waypoints: mode 'waypoints' needs at least one waypoint")
    if not s.queries:
        raise ScenarioError(f"{where}: queries: a scenario needs at least one query")
    for i, q in enumerate(s.queries):
        at = f"{where}: queries[{i}]"
        if (q.text is None) == (q.image is None):
            raise ScenarioError(f"{at}: give exactly one of text or image")
        if q.text is not None and not q.text.strip():
            raise ScenarioError(f"{at}.text: empty query")
        if (q.target.category is None) == (q.target.object is None):
            raise ScenarioError(f"{at}.target: give exactly one of category or object")
        if q.target.also and q.target.category is None:
            raise ScenarioError(f"{at}.target.also: only a category target takes further categories")
        try:
            for name in q.target.also:
                assets.category(name)
        except SimError as exc:
            raise ScenarioError(f"{at}.target.also: {exc}") from None
        try:
            if q.target.category is not None:
                assets.category(q.target.category)
            if q.image is not None:
                cat = assets.category(q.image.category)
                if q.image.variant is not None:
                    cat.variant(q.image.variant)
        except SimError as exc:
            raise ScenarioError(f"{at}: {exc}") from None
        if q.time_limit_s <= 0:
            raise ScenarioError(f"{at}.time_limit_s: must be > 0")
    for i, e in enumerate(s.events):
        at = f"{where}: events[{i}]"
        if e.at in ("before_query", "during_query"):
            if e.query is None or not 0 <= e.query < len(s.queries):
                raise ScenarioError(f"{at}.query: {e.at!r} needs a query index in 0..{len(s.queries) - 1}")
        elif e.query is not None:
            raise ScenarioError(f"{at}.query: only before_query / during_query events take a query index")
        if e.action in ("move", "remove") and not e.object:
            raise ScenarioError(f"{at}.object: a {e.action} event names the object id")
        if e.action == "add":
            if not e.category:
                raise ScenarioError(f"{at}.category: an add event names the category")
            try:
                cat = assets.category(e.category)
                if e.variant is not None:
                    cat.variant(e.variant)
            except SimError as exc:
                raise ScenarioError(f"{at}: {exc}") from None


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario file holds a mapping at the top level")
    if "source" in data:
        raise ScenarioError(f"{source}: unknown field 'source'")
    try:
        scenario = from_dict(Scenario, data, "")
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    scenario = dataclasses.replace(scenario, source=source)
    _check_semantics(scenario, source)
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{path}:{line} is not valid YAML ({getattr(exc, 'problem', exc)})") from None
    try:
        return parse_scenario(data, str(path))
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(str(path)) else f"{path}: {msg.lstrip(': ')}") from None


def scenario_to_dict(s: Scenario) -> dict:
    """Plain data (for writing suites and for logging exactly what ran)."""
    def clean(v):
        if dataclasses.is_dataclass(v):
            return {f.name: clean(getattr(v, f.name)) for f in dataclasses.fields(v)
                    if f.name != "source" and getattr(v, f.name) != _default_of(type(v), f)}
        if isinstance(v, tuple):
            return [clean(x) for x in v]
        return v
    return clean(s)


def _default_of(cls: type, f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def categories_named(text: str) -> set[str]:
    """The asset categories whose name or a synonym is exactly this text ("ball": tennis and soccer)."""
    from robot_sim.world import assets

    words = text.strip().lower()
    return {c.name for c in assets.CATEGORIES if words == c.name or words in c.synonyms}


def uncounted_categories(q: QuerySpec, present: set[str]) -> list[str]:
    """Categories in the flat that the query's text names but its target does not count.

    Scoring such a query against one of them would fail a robot that found what it was asked for.
    """
    if q.text is None or q.target.category is None:
        return []
    counted = {q.target.category, *q.target.also}
    return sorted(c for c in categories_named(q.text) if c in present and c not in counted)
