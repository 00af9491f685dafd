"""Training texts for the image encoder's projection head, built from the asset library.

Each text carries the set of categories it may describe (synonyms such as "dish" or "ball" are
shared) and the colour it names, or None. A crop of category c and colour k is a positive for a
text when c is in the text's categories and the text names colour k or no colour: "a mug",
"a red mug" and "something to drink coffee or tea from" all describe a red mug, "a blue mug" does
not. Colour texts for every library colour (not only the ones a category ships in) are negatives,
so colour words are learned as colour, not as a category's habit.

The benchmark's paraphrases (scenarios/bench_queries.py) are written apart from these and are
checked never to coincide with one of them.
"""
from __future__ import annotations

from dataclasses import dataclass

from robot_sim.world.assets import CATEGORIES, COLOURS
from robot_sim.world.furniture import FURNITURE

BACKGROUND = "background"
BACKGROUND_TEXTS = ("a wall", "the floor", "a painted wall", "a tiled floor", "a wooden floor", "an empty room",
                    "the ceiling", "a corner of a room", "a door opening")
# Furniture gives crops the robot sees in every frame; naming it keeps those crops from being
# pulled onto small-object texts. Its extra names come from furniture, not from the benchmark.
FURNITURE_NAMES: dict[str, tuple[str, ...]] = {
    "bed": ("a bed to sleep in",), "nightstand": ("bedside table",), "wardrobe": ("closet", "cupboard for clothes"),
    "desk": ("writing desk", "work desk"), "chair": ("a chair to sit on",), "sofa": ("settee",),
    "coffee table": ("low table",), "tv stand": ("television stand", "tv cabinet"), "bookshelf": ("bookcase", "shelf"),
    "kitchen counter": ("countertop", "kitchen cabinet"), "fridge": ("refrigerator",), "dining table": ("kitchen table",),
    "sink cabinet": ("sink", "washbasin"), "bathtub": ("bath", "tub"), "shoe rack": ("shoe shelf",),
    "console table": ("side table", "hall table"),
}


@dataclass(frozen=True)
class TrainText:
    text: str
    categories: frozenset[str]
    colour: str | None


def _article(word: str) -> str:
    return "an" if word[0] in "aeiou" else "a"


def _plain_templates(name: str) -> list[str]:
    return [name, f"{_article(name)} {name}", f"the {name}", f"a photo of {_article(name)} {name}"]


def _colour_templates(colour: str, name: str) -> list[str]:
    return [f"{_article(colour)} {colour} {name}", f"{colour} {name}", f"the {colour} {name}",
            f"{_article(name)} {name} that is {colour}"]


def category_terms() -> dict[str, list[str]]:
    """Category -> its names (canonical + synonyms)."""
    terms = {c.name: [c.name, *c.synonyms] for c in CATEGORIES}
    for kind in FURNITURE:
        extra = [t for t in FURNITURE_NAMES.get(kind, ()) if not t.startswith("a ")]
        terms[kind] = [kind, *extra]
    return terms


def training_texts() -> list[TrainText]:
    by_text: dict[tuple[str, str | None], set[str]] = {}

    def add(text: str, category: str, colour: str | None) -> None:
        by_text.setdefault((text, colour), set()).add(category)

    descriptions = {c.name: c.description for c in CATEGORIES if c.description}
    for kind, extra in FURNITURE_NAMES.items():
        for t in extra:
            if t.startswith("a "):
                descriptions.setdefault(kind, t)
    for category, names in category_terms().items():
        for i, name in enumerate(names):
            for t in _plain_templates(name) if i == 0 else [name, f"{_article(name)} {name}"]:
                add(t, category, None)
            for colour in COLOURS:
                for t in _colour_templates(colour, name) if i == 0 else [f"{_article(colour)} {colour} {name}"]:
                    add(t, category, colour)
        if category in descriptions:
            add(descriptions[category], category, None)
    for t in BACKGROUND_TEXTS:
        add(t, BACKGROUND, None)
    return [TrainText(text, frozenset(cats), colour) for (text, colour), cats in sorted(by_text.items(), key=lambda kv: kv[0][0])]
