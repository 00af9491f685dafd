import pytest

from falh.config import PRESETS, FalhConfig, config_from_dict, preset
from falh.errors import FalhError
from falh.perception import IMAGE_ENCODERS
from falh.registry import Registry


def test_presets_build_and_differ_from_default():
    assert set(PRESETS) >= {"default", "paper", "fast"}
    assert preset("paper").memory.yaw_bins == 1
    assert preset("retain").memory.retain_unrefuted_m > 0 and FalhConfig().memory.retain_unrefuted_m == 0
    assert preset("default") == FalhConfig()


BACKENDS = ("box_proposer", "box_segmenter", "full_segmenter", "image_encoder", "text_encoder", "detector")


def test_the_default_pipeline_is_the_embedded_models_never_test_doubles():
    default = FalhConfig().perception
    assert preset("embedded").perception == default
    assert not any(getattr(default, name).startswith("test-") for name in BACKENDS)
    doubles = preset("test-doubles").perception
    assert all(getattr(doubles, name).startswith("test-") for name in BACKENDS)


def test_overrides_by_name_and_int_to_float():
    cfg = config_from_dict({"memory": {"cell_size_m": 1, "yaw_bins": 4}, "fine_search": {"lift": {"erode_px": 2}}})
    assert cfg.memory.cell_size_m == 1.0 and cfg.memory.yaw_bins == 4 and cfg.fine_search.lift.erode_px == 2
    assert cfg.localizer == FalhConfig().localizer


@pytest.mark.parametrize(
    "data, words",
    [
        ({"memroy": {}}, r"config: unknown field\(s\) memroy"),
        ({"localizer": {"topk": 3}}, r"localizer: unknown field\(s\) topk"),
        ({"fine_search": {"lift": {"eps": 1}}}, r"fine_search.lift: unknown field\(s\) eps"),
        ({"memory": {"yaw_bins": "8"}}, "memory.yaw_bins: expected int"),
        ({"memory": {"yaw_bins": 0}}, "memory.yaw_bins: must be >= 1"),
        ({"localizer": {"lambda_per_m": -1.0}}, "lambda_per_m"),
        ({"memory": 3}, "memory: expected a mapping"),
    ],
)
def test_bad_overrides_name_the_field(data, words):
    with pytest.raises(FalhError, match=words):
        config_from_dict(data)


def test_unknown_preset_lists_valid():
    with pytest.raises(FalhError, match="default, dimmed-crops, embedded, every-look, fast, object-candidates, oracle-masks, paper, plain-crops, retain, retain-forget, test-doubles, untrimmed"):
        preset("nope")


def test_registry_unknown_name_lists_valid_names_and_refuses_duplicates():
    reg: Registry[int] = Registry("widget")
    reg.register("b", lambda: 2)
    reg.register("a")(lambda: 1)
    assert reg.create("a") == 1 and reg.names() == ["a", "b"]
    with pytest.raises(FalhError, match="unknown widget 'c'; valid names: a, b"):
        reg.create("c")
    with pytest.raises(FalhError, match="already registered"):
        reg.register("a", lambda: 3)
    with pytest.raises(FalhError, match="test-color-encoder"):
        IMAGE_ENCODERS.create("clip-typo", FalhConfig().perception)
