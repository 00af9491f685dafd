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


# More ways to describe each object (shape, material, where it lives, what it is for), so the
# head is trained towards a wider region of the sentence space than one name and one
# description. Written for training only; the benchmark's paraphrases are separate and checked.
MORE_DESCRIPTIONS: dict[str, tuple[str, ...]] = {
    "mug": ("a ceramic drinking vessel with a handle", "a large cup for tea"),
    "bowl": ("a round deep dish", "a kitchen bowl"),
    "plate": ("a round flat piece of tableware", "a dish for serving a meal"),
    "banana": ("a long yellow fruit", "a ripe banana"),
    "apple": ("a round red or green fruit", "a fresh apple"),
    "orange": ("a round citrus fruit with thick peel", "a sweet orange"),
    "lemon": ("a yellow sour fruit", "a fresh lemon"),
    "bottle": ("a tall narrow container with a cap", "a plastic bottle with a lid"),
    "spray bottle": ("a bottle with a spray nozzle", "a plastic bottle with a pump nozzle"),
    "can": ("a cylindrical metal container", "a sealed metal cylinder"),
    "cereal box": ("a tall cardboard food box", "a printed cardboard carton"),
    "pitcher": ("a jug with a spout and handle", "a serving jug"),
    "power drill": ("a handheld electric tool", "a handheld motor tool"),
    "hammer": ("a hand tool with a heavy head", "a heavy-headed tool"),
    "scissors": ("a cutting tool with two blades", "a tool with finger holes"),
    "soccer ball": ("a round ball for sport", "a black and white patterned ball"),
    "tennis ball": ("a small round sports ball", "a yellow-green felt ball"),
    "rubiks cube": ("a small cube puzzle with coloured faces", "a rubik's cube"),
    "toy airplane": ("a small model aircraft", "a plastic jet"),
    "frying pan": ("a flat pan with a long handle", "a cooking pan for the stove"),
    "sponge": ("a soft block for cleaning", "a soft foam pad"),
    "spatula": ("a flat kitchen tool with a handle", "a cooking utensil"),
    "teddy bear": ("a plush bear toy", "a fluffy toy animal"),
    "rubber duck": ("a small floating toy", "a squeaky toy"),
    "book": ("a bound book with pages", "a paperback"),
    "laptop": ("a portable computer with a screen", "an open laptop"),
    "potted plant": ("a plant in a flower pot", "a leafy plant"),
    "shoe": ("a piece of footwear", "a leather shoe"),
    "vase": ("a decorative vessel", "a ceramic vase"),
    "table lamp": ("a lamp with a shade", "a small electric light"),
    "remote control": ("a small handheld controller", "a handset with buttons"),
    "cushion": ("a soft square pillow", "a padded square cushion"),
    "alarm clock": ("a small clock for the nightstand", "a clock that rings"),
    "backpack": ("a bag with two straps", "a travel rucksack"),
    "towel": ("a soft absorbent cloth", "a terry cloth"),
    "tissue box": ("a small box of paper tissues", "a small cardboard box with a slot on top"),
    "keyboard": ("a computer input device with keys", "a flat keyboard"),
    "laundry basket": ("a large woven basket", "a washing basket"),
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
        for t in MORE_DESCRIPTIONS.get(category, ()):
            add(t, category, None)
    for t in BACKGROUND_TEXTS:
        add(t, BACKGROUND, None)
    return [TrainText(text, frozenset(cats), colour) for (text, colour), cats in sorted(by_text.items(), key=lambda kv: kv[0][0])]
