"""Write the built-in evaluation suites `scenarios/{static,dynamic,tuning}/*.yaml`.

Each file is one apartment (episode) with 10 queries chosen by seed from the objects really in it:
plain names, synonyms, colour-qualified names (targeting that one object), descriptions
("something to drink coffee from") and reference-image queries. The dynamic suite also moves
objects after exploration and between / during queries, so that some targets are relocated.

The `tuning` and `tuning-b` suites are built like `dynamic` (static and relocated targets) on
flats of their own: judge a closed-loop change there first, then run the reported `static` and
`dynamic` suites once.

    python tools/make_suites.py            # all three
    python tools/make_suites.py tuning     # only the named suites
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import yaml

from robot_sim.errors import SimError
from robot_sim.world import ApartmentConfig, assets, build_apartment
from scenarios.spec import categories_named

SUITES = Path(__file__).resolve().parents[1] / "scenarios"
# Seeds 300+: never used to train the image head (scenarios.encoder_data.TRAIN_SEEDS is 100-163).
STATIC = [(301, "two_room"), (302, "studio"), (303, "corridor"), (304, "two_room"), (305, "studio")]
DYNAMIC = [(201, "two_room"), (202, "studio"), (203, "corridor"), (204, "two_room"), (205, "studio")]
# Seeds 400+: apart from the reported suites and from training (held out for tuning).
TUNING = [(401, "two_room"), (402, "studio"), (403, "corridor"), (404, "two_room"), (405, "studio")]
# A second tuning suite on fresh flats (session 32): after some thirty sessions of keeping what
# scored best on `tuning`, its baseline is a lucky draw (three of its successes are lost by
# nearly any change), so a screen is judged on flats that chose nothing.
TUNING_B = [(406, "two_room"), (407, "studio"), (408, "corridor"), (409, "two_room"), (410, "studio")]
SUITE_EPISODES = {"static": STATIC, "dynamic": DYNAMIC, "tuning": TUNING, "tuning-b": TUNING_B}
WITH_EVENTS = ("dynamic", "tuning", "tuning-b")
QUERIES_PER_EPISODE = 10
KINDS = ["name", "name", "synonym", "colour", "description", "image", "name", "colour", "synonym", "image"]


def _queries(apt, rng: np.random.Generator) -> list[dict]:
    by_category: dict[str, list] = {}
    for o in apt.registry:
        by_category.setdefault(o.category, []).append(o)
    categories = sorted(by_category)
    picked = [categories[int(k)] for k in rng.permutation(len(categories))[:QUERIES_PER_EPISODE]]
    queries = []
    for kind, name in zip(KINDS, picked):
        cat = assets.category(name)
        instances = by_category[name]
        q: dict = {"kind": kind, "target": {"category": name}}
        if kind == "name":
            q["text"] = name
        elif kind == "synonym":
            q["text"] = cat.synonyms[int(rng.integers(len(cat.synonyms)))]
            # A synonym shared by another category in the flat ("ball") counts either object as found.
            also = sorted(categories_named(q["text"]) & set(by_category) - {name})
            if also:
                q["target"]["also"] = also
        elif kind == "description":
            q["text"] = cat.description
        elif kind == "colour":
            obj = instances[int(rng.integers(len(instances)))]
            q["text"] = f"the {obj.colour} {name}"
            q["target"] = {"object": obj.id}
        elif kind == "image":
            obj = instances[int(rng.integers(len(instances)))]
            q["image"] = {"category": name, "variant": obj.variant, "seed": int(rng.integers(1000))}
        queries.append(q)
    return queries


def _dynamic_events(apt, queries: list[dict], rng: np.random.Generator) -> list[dict]:
    """Three targets move after exploration; one more before query 6 and one 5 s into query 8."""
    def target_object(q: dict) -> str:
        if "object" in q["target"]:
            return q["target"]["object"]
        return sorted(o.id for o in apt.registry.by_category(q["target"]["category"]))[0]

    events = []
    order = [int(k) for k in rng.permutation(len(queries))]
    after_exploration = [i for i in order if i not in (6, 8)][:3]
    for i in after_exploration:
        events.append({"action": "move", "at": "after_exploration", "object": target_object(queries[i]), "seed": int(rng.integers(1000))})
    events.append({"action": "move", "at": "before_query", "query": 6, "object": target_object(queries[6]), "seed": int(rng.integers(1000))})
    events.append({"action": "move", "at": "during_query", "query": 8, "after_s": 5.0, "object": target_object(queries[8]),
                   "seed": int(rng.integers(1000))})
    return events


def _make_feasible(apt, events: list[dict], rng: np.random.Generator, tries: int = 20) -> None:
    """Carry the moves out in order on the freshly built flat and draw a new seed for one that
    finds no free, stable spot (tuning-b/410's backpack had none in a studio), so that a suite
    never stops on its own event. Files whose events all work keep their draws byte for byte."""
    for event in events:
        for _ in range(tries):
            try:
                apt.move_object(event["object"], seed=event["seed"])
                break
            except SimError:
                event["seed"] = int(rng.integers(1000))
        else:
            raise SystemExit(f"no seed in {tries} tries moves {event['object']} ({event['at']})")


def write(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml.safe_dump(data, sort_keys=False, width=120))
    os.replace(tmp, path)


def main(argv: list[str]) -> None:
    unknown = [name for name in argv if name not in SUITE_EPISODES]
    if unknown:
        raise SystemExit(f"unknown suite(s) {unknown}; suites: {list(SUITE_EPISODES)}")
    for suite in argv or list(SUITE_EPISODES):
        episodes = SUITE_EPISODES[suite]
        folder = SUITES / suite
        folder.mkdir(parents=True, exist_ok=True)
        for seed, template in episodes:
            rng = np.random.default_rng([seed, 77])
            with build_apartment(ApartmentConfig(seed=seed, template=template)) as apt:
                queries = _queries(apt, rng)
                data = {"name": f"{suite}-{seed}-{template}", "world": {"seed": seed, "template": template},
                        "queries": queries}
                if suite in WITH_EVENTS:
                    data["events"] = _dynamic_events(apt, queries, rng)
                    _make_feasible(apt, data["events"], rng)
            write(folder / f"{seed}_{template}.yaml", data)
            print(f"wrote {folder / f'{seed}_{template}.yaml'}")


if __name__ == "__main__":
    main(sys.argv[1:])
