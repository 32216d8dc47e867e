"""The Fig. 6 pictures: marks where the points project, disparity colours, model pose, plot."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_ros.core import figures as fig
from mocap_ros.core.body_model import load_body_model

CAMERA = fig.Intrinsics(fx=300.0, fy=300.0, cx=160.0, cy=120.0)
DIMS = load_body_model().dimensions
ARM_DOWN = np.zeros(4)
#: theta2 = +pi/2 raises the arm sideways; with the elbow straight the hand points outwards,
#: with theta2 = pi (at the limit or not) it would point up: use a sideways raise.
ARM_SIDEWAYS = np.array([0.0, np.pi / 2, 0.0, 0.0])


def _mask(image: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.all(image == np.array(colour, dtype=np.uint8), axis=2)


def test_marks_head_yellow_and_hands_green_where_they_project() -> None:
    image = np.full((240, 320, 3), 90, dtype=np.uint8)
    estimates = {'head': [0.0, 0.0, 2.0], 'left_hand': [0.4, 0.2, 2.0], 'right_hand': None}
    out = fig.mark_regions(image, CAMERA, estimates)
    assert np.all(image == 90), 'the input image is not drawn on'
    yellow = np.argwhere(_mask(out, fig.HEAD_COLOUR))
    green = np.argwhere(_mask(out, fig.HAND_COLOUR))
    assert yellow.size and green.size
    # Circle pixels sit around the projections: head (160, 120), left hand (220, 150).
    assert np.allclose(yellow.mean(axis=0), [120, 160], atol=4)
    assert np.abs(green[:, 1] - 220).max() <= 20 and np.abs(green[:, 0] - 150).max() <= 20
    assert not _mask(out[:, :100], fig.HAND_COLOUR).any(), 'no mark for a region not found'


def test_marks_accept_mono_images_and_skip_points_behind_the_camera() -> None:
    image = np.zeros((240, 320), dtype=np.uint8)
    out = fig.mark_regions(image, CAMERA, {'head': [0.0, 0.0, -1.0]},
                           truth={'head': [0.0, 0.0, 2.0]})
    assert out.shape == (240, 320, 3)
    assert not _mask(out, fig.HEAD_COLOUR).any()
    assert _whitish(out).any(), 'the true head is marked'


def test_disparity_colours_near_red_far_blue_invalid_black() -> None:
    disparity = np.array([[-1.0, 2.0, 60.0, np.nan]], dtype=np.float32)
    out = fig.colour_disparity(disparity, min_disparity=0.0, max_disparity=64.0)
    assert out.shape == (1, 4, 3)
    assert np.all(out[0, 0] == 0) and np.all(out[0, 3] == 0)
    far, near = out[0, 1].astype(int), out[0, 2].astype(int)
    assert far[0] > far[2], 'small disparity (far) is blue'
    assert near[2] > near[0], 'large disparity (near) is red'


def _whitish(image: np.ndarray) -> np.ndarray:
    """Pixels of the (anti-aliased) white truth marks."""
    return np.all(image > 200, axis=2)


def _colour_pixels(image: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Pixels whose hue matches one of the links (shading scales the colour)."""
    found = np.zeros(image.shape[:2], dtype=bool)
    for name in names:
        base = np.array(fig.LINK_COLOURS[name], dtype=float)
        ratio = image.astype(float) / base
        found |= (np.ptp(ratio, axis=2) < 0.08) & (ratio[:, :, 0] > 0.3)
    return found


def test_model_follows_the_arm_angles() -> None:
    view = fig.View(azimuth=0.0, elevation=0.0)  # straight in front: left arm on the right
    down = fig.render_model(DIMS, ARM_DOWN, ARM_DOWN, view=view)
    raised = fig.render_model(DIMS, ARM_SIDEWAYS, ARM_DOWN, view=view)
    assert down.shape == (240, 320, 3)
    left_arm = ('l_upper_arm', 'l_forearm')
    cols_down = np.argwhere(_colour_pixels(down, left_arm))[:, 1]
    cols_up = np.argwhere(_colour_pixels(raised, left_arm))[:, 1]
    assert cols_down.size and cols_up.size
    assert cols_down.mean() > 160, "the person's left arm is on the viewer's right"
    assert cols_up.max() > cols_down.max() + 40, 'raised sideways, it reaches further out'
    right_arm = ('r_upper_arm', 'r_forearm')
    assert np.argwhere(_colour_pixels(raised, right_arm))[:, 1].mean() < 160


def test_model_without_estimate_still_draws_the_truth() -> None:
    out = fig.render_model(DIMS, None, None, truth=(ARM_SIDEWAYS, ARM_DOWN))
    assert _whitish(out).sum() > 50
    assert not _colour_pixels(out, ('l_upper_arm',)).any()


def test_panel_is_the_images_side_by_side_with_a_footer() -> None:
    a = np.zeros((240, 320, 3), dtype=np.uint8)
    b = np.zeros((120, 160, 3), dtype=np.uint8)  # resized to the first one's height
    panel = fig.compose_panel([a, b, a], ['a', 'b', 'c'], footer='t 0.00 s')
    assert panel.shape == (240 + 22, 3 * 320 + 2 * 4, 3)
    assert fig.compose_panel([a], ['a']).shape == (240, 320, 3)


def test_joint_angle_plot_draws_truth_and_estimates() -> None:
    names = ('l_y_shoulder', 'l_p_shoulder', 'r_y_shoulder', 'r_p_shoulder')
    t = np.linspace(0.0, 5.0, 50)
    truth = np.stack([10 * np.sin(t + k) for k in range(4)], axis=1)
    estimate = truth[::2] + 3.0
    estimate[3, 1] = np.nan  # a missing joint value is skipped, not drawn at 0
    out = fig.joint_angle_plot(names, t, truth, t[::2], estimate, size=(800, 400), columns=2,
                               title='test')
    assert out.shape == (400, 800, 3)
    assert (out.sum(axis=2) == 0).sum() > 200, 'black truth lines'
    for colour in fig.ESTIMATE_COLOURS[:2]:
        assert _mask(out, colour).sum() > 50, 'estimates of both arms'


@pytest.mark.parametrize('span', [0.5, 7.0, 130.0, 400.0])
def test_tick_steps_are_round(span: float) -> None:
    step = fig._nice_step(span)
    mantissa = step / 10 ** np.floor(np.log10(step))
    assert np.isclose(mantissa, [1, 2, 5, 10]).any()
    assert 2 <= span / step <= 8
