"""The retrieval bench's hit rule, as the issue defines it: a ranked mask is a hit when it covers
>= 0.5 of the target's area; the strict variant also needs >= 0.5 of the mask on the target."""
import numpy as np

from scenarios.bench_perception import _hits


def _mask(y0, y1, x0, x1, shape=(20, 20)):
    m = np.zeros(shape, bool)
    m[y0:y1, x0:x1] = True
    return m


def test_a_large_mask_over_the_target_is_a_hit_but_not_a_strict_one():
    target = _mask(5, 9, 5, 9)  # 16 px
    table = _mask(0, 20, 0, 20)  # covers all of it, but only 4 % of it is the target
    half = _mask(5, 7, 5, 9)  # exactly half of the target
    sliver = _mask(5, 6, 5, 9)  # a quarter
    order = np.arange(1)
    assert _hits(table[None], order, [target], 1) and not _hits(table[None], order, [target], 1, strict=True)
    assert _hits(half[None], order, [target], 1, strict=True)
    assert not _hits(sliver[None], order, [target], 1)


def test_only_the_top_k_ranked_masks_count():
    target = _mask(5, 9, 5, 9)
    masks = np.stack([_mask(12, 16, 12, 16), _mask(0, 2, 0, 2), target])
    assert not _hits(masks, np.array([0, 1, 2]), [target], 2)
    assert _hits(masks, np.array([0, 1, 2]), [target], 3)
    assert _hits(masks, np.array([2, 0, 1]), [target], 1)


def test_near_duplicate_paraphrases_are_recognised():
    from scenarios.bench_perception import near_training_text

    training = {"a puzzle cube", "a coffee mug"}
    assert near_training_text("a twisty puzzle cube", training)
    assert not near_training_text("a colourful cube toy to solve", training)
    assert not near_training_text("my coffee cup", training)  # one shared content word is not a copy


def test_the_reported_seeds_exclude_the_tuning_seeds_and_training_apartments():
    from scenarios.bench_perception import BenchConfig, bench_seeds
    from scenarios.encoder_data import TRAIN_SEEDS, TUNING_BENCH_SEEDS

    reported = bench_seeds(BenchConfig())
    assert len(reported) >= 16 and not set(reported) & set(TUNING_BENCH_SEEDS)
    for bad in ((TRAIN_SEEDS[0],), (), (0, 0)):
        try:
            bench_seeds(BenchConfig(seeds=bad))
        except ValueError as exc:
            assert "seeds" in str(exc)
        else:
            raise AssertionError(f"seeds {bad} were accepted")


def test_seed_lists_parse_as_written():
    import argparse

    import pytest

    from scenarios.commands._args import seed_ranges

    assert seed_ranges("0-3,20-22") == (0, 1, 2, 3, 20, 21, 22)
    assert seed_ranges("5") == (5,)
    for bad in ("3-1", "a-b", "1,,2"):
        with pytest.raises(argparse.ArgumentTypeError):
            seed_ranges(bad)


def test_apartment_queries_rank_the_masks_of_every_frame_together():
    """Frame 1 shows the mug, whose mask scores 0.5; frame 2 shows only a can at 0.6. Each
    frame's own top-1 for "a mug" is right or absent, but the apartment's best mask is the can."""
    from scenarios.bench_perception import _apartment_best

    mug, can = _mask(5, 9, 5, 9), _mask(2, 8, 10, 16)
    texts = {"apartment_top1": np.array([[1.0, 0.0]], np.float32)}  # "a mug" along feature axis 0
    best: dict = {}
    _apartment_best(best, mug[None], np.array([[0.5, 0.866]], np.float32), texts, ["mug"], {7: ("mug", "white", "a")}, {7: mug})
    assert best[("apartment_top1", "mug")][1:] == (True, True, "target")
    _apartment_best(best, can[None], np.array([[0.6, 0.8]], np.float32), texts, ["mug"], {8: ("can", "red", "a")}, {8: can})
    assert best[("apartment_top1", "mug")] == (np.float32(0.6), False, False, "other_object")
    _apartment_best(best, mug[None], np.array([[0.55, 0.835]], np.float32), texts, ["mug"], {7: ("mug", "white", "a")}, {7: mug})
    assert best[("apartment_top1", "mug")][1] is False  # a lower-scoring view of the mug changes nothing


def test_a_missed_apartment_query_says_what_its_best_mask_lies_on():
    """The kinds of miss, told apart by where the winning mask's pixels lie; a mask that covers
    half the target is a hit, however much else it holds."""
    from scenarios.bench_perception import _winner_kind

    mug, can, shelf = _mask(5, 9, 5, 9), _mask(2, 8, 10, 16), _mask(0, 20, 0, 4)
    objects, gt = {7: ("mug", "white", "a"), 8: ("can", "red", "a")}, {7: mug, 8: can}
    assert _winner_kind(mug, "mug", objects, gt) == "target"
    assert _winner_kind(_mask(5, 9, 5, 6), "mug", objects, gt) == "target_part"  # a quarter of the mug
    assert _winner_kind(mug | shelf | _mask(9, 20, 4, 9), "mug", objects, gt) == "target"  # the mug on its shelf
    assert _winner_kind(can, "mug", objects, gt) == "other_object"
    assert _winner_kind(shelf, "mug", objects, gt) == "structure"


def test_bench_frames_carry_a_noisy_detail_image_only_when_perception_asks():
    import dataclasses

    from falh.config import EMBEDDED_PERCEPTION
    from scenarios.bench_perception import BenchConfig, render_bench_frames

    plain_perception = dataclasses.replace(EMBEDDED_PERCEPTION, detail_crops="off")
    plain = render_bench_frames(BenchConfig(seeds=(4,), views_per_apartment=1, sensor_noise=True,
                                            perception=plain_perception))[0][0].view
    assert plain.rgb_detail is None
    assert EMBEDDED_PERCEPTION.detail_crops != "off"
    view = render_bench_frames(BenchConfig(seeds=(4,), views_per_apartment=1, sensor_noise=True))[0][0].view
    assert np.array_equal(view.rgb, plain.rgb)  # the detail image's noise draws from its own stream
    assert view.rgb_detail.shape == (480, 848, 3) and view.frame().detail_scale == 2
    blocks = view.rgb_detail.reshape(240, 2, 424, 2, 3).astype(float).mean(axis=(1, 3))
    assert 0.3 < np.median(np.abs(blocks - view.rgb)) < 6.0  # the same view, with noise of its own
