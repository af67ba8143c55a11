"""Reward detectors on frames rendered from the simulated tasks (positive and negative cases)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_modem.rewards import (
    ImageDifferenceDetector,
    LuvColourDetector,
    UprightDepthDetector,
    mean_abs_difference,
    mean_uv,
    pixels_nearer_than,
    push_rewards,
    rectangle_mask,
    window_mask,
)
from tests.rewards.scenes import Scene

SIZE = 96
PUSH_GOAL = np.array([0.48, -0.1, 0.866])  # planar-push goal, at the block's top face
BLOCK_COLOUR = np.array([[[0.85, 0.15, 0.1]]], dtype=np.float32)  # the block's material rgba


@pytest.fixture(scope="module")
def planar_push():
    scene = Scene("planar_push")
    yield scene
    scene.close()


@pytest.fixture(scope="module")
def bin_pick():
    scene = Scene("bin_pick")
    yield scene
    scene.close()


def block_detector() -> LuvColourDetector:
    # target hue from the material colour, not from any rendered frame
    return LuvColourDetector(target_uv=tuple(mean_uv(BLOCK_COLOUR, np.ones((1, 1), bool))), max_angle=0.35)


def test_luv_detector_block_on_goal_vs_elsewhere(planar_push):
    mask = planar_push.region_mask("right", PUSH_GOAL, 0.02, 0.015, SIZE)
    assert 10 < mask.sum() < 200
    detector = block_detector()
    planar_push.place_object([0.48, 0.28, 0.845])  # reset area, far from the goal
    far = planar_push.render("right", SIZE)
    planar_push.place_object([0.48, 0.0, 0.845])  # 10 cm short of the goal
    near_miss = planar_push.render("right", SIZE)
    planar_push.place_object([0.48, -0.1, 0.845], quat=(math.cos(0.1), 0, 0, math.sin(0.1)))  # on it, turned
    solved = planar_push.render("right", SIZE)
    assert detector(solved, mask)
    assert not detector(far, mask)
    assert not detector(near_miss, mask)
    assert detector.angle(solved, mask) < 0.1 < 0.35 < detector.angle(far, mask)


def test_luv_detector_ignores_brightness(planar_push):
    """Hue angle, not intensity: a darker frame of the solved scene still counts as solved."""
    mask = planar_push.region_mask("right", PUSH_GOAL, 0.02, 0.015, SIZE)
    planar_push.place_object([0.48, -0.1, 0.845])
    solved = planar_push.render("right", SIZE)
    darker = (solved.astype(np.float32) * 0.6).astype(np.uint8)
    assert block_detector()(darker, mask)


def test_push_rewards_over_an_episode(planar_push):
    mask = planar_push.region_mask("right", PUSH_GOAL, 0.02, 0.015, SIZE)
    frames = []
    for y in np.linspace(0.28, -0.1, 10):  # block pushed from its reset area onto the goal and held
        planar_push.place_object([0.48, y, 0.845])
        frames.append(planar_push.render("right", SIZE))
    frames += [frames[-1]] * 5
    rewards, success = push_rewards(np.stack(frames), mask, block_detector())
    assert rewards.dtype == np.float32 and rewards.shape == (15,)
    assert rewards[:5].sum() == 0 and rewards[-6:].sum() == 6
    assert success
    _, short_success = push_rewards(np.stack(frames[:11]), mask, block_detector())
    assert not short_success  # fewer than 5 solved steps


def test_image_difference_detects_a_dropped_block(bin_pick):
    drop_point = np.array([0.575, 0.0, 0.83])
    col, row = np.round(bin_pick.project("top", drop_point[None], SIZE)[0]).astype(int)
    mask = window_mask((SIZE, SIZE), row, col, 8)
    detector = ImageDifferenceDetector(threshold=0.15)
    bin_pick.place_object([0.5, 0.0, 1.6])  # held high above the bin, out of the top camera's window
    held = bin_pick.render("top", SIZE)
    bin_pick.place_object(drop_point + [0, 0, 0.0254])  # released: lands at the drop point
    dropped = bin_pick.render("top", SIZE)
    assert detector(held, dropped, mask)
    # empty grasp: the block stayed where it was in the bin, nothing changes at the drop point
    bin_pick.place_object([0.42, -0.18, 0.856])
    before = bin_pick.render("top", SIZE)
    rng = np.random.default_rng(0)
    after = np.clip(before.astype(np.int16) + rng.integers(-6, 7, before.shape), 0, 255).astype(np.uint8)
    assert not detector(before, after, mask)
    assert mean_abs_difference(before, after, mask) < 0.05


def test_depth_upright_vs_lying(bin_pick):
    camera_height = 2.2  # top camera straight above the bin floor (z = 0.83)
    detector = UprightDepthDetector(max_depth_m=camera_height - (0.83 + 0.11), min_pixels=10)
    mask = bin_pick.region_mask("top", [0.5, 0.0, 0.83], 0.22, 0.32, SIZE)
    half_turn_about_y = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)
    bin_pick.move_arm_away()  # official check: open the hand and move it out of the way first
    bin_pick.place_object([0.5, 0.05, 0.83 + 0.0762], quat=half_turn_about_y)  # 15 cm axis vertical
    standing = bin_pick.render("top", SIZE, depth=True)
    bin_pick.place_object([0.5, 0.05, 0.856])
    lying = bin_pick.render("top", SIZE, depth=True)
    assert detector(standing, mask)
    assert not detector(lying, mask)
    assert pixels_nearer_than(lying, mask, detector.max_depth_m) == 0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: mean_uv(np.zeros((4, 4)), np.ones((4, 4), bool)), "image must be an RGB image"),
        (lambda: mean_uv(np.zeros((4, 4, 3), np.uint8), np.ones((3, 4), bool)), "mask must have the image"),
        (lambda: mean_uv(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), bool)), "selects no pixel"),
        (lambda: mean_uv(np.full((2, 2, 3), 2.0), np.ones((2, 2), bool)), "in \\[0, 1\\]"),
        (lambda: LuvColourDetector(target_uv=(0.0, 0.0)), "target_uv"),
        (lambda: ImageDifferenceDetector(threshold=1.5), "threshold"),
        (lambda: UprightDepthDetector(max_depth_m=-1.0), "max_depth_m"),
        (lambda: pixels_nearer_than(np.zeros((4, 4), np.uint8), np.ones((4, 4)), 1.0), "metric depth"),
        (lambda: rectangle_mask((10, 10), 5, 3, 0, 4), "top < bottom"),
        (lambda: window_mask((10, 10), 20, 2, 3), "window centre"),
        (
            lambda: mean_abs_difference(np.zeros((4, 4, 3)), np.zeros((5, 4, 3)), np.ones((4, 4))),
            "same shape",
        ),
    ],
)
def test_bad_inputs_name_the_field(call, message):
    with pytest.raises(ValueError, match=message):
        call()
