"""Drawing primitives against a direct evaluation of their coverage rule at every pixel."""

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from aimbot import draw_circle, draw_disc, draw_line

COLOR = np.array([250.0, 20.0, 135.0])
coordinates = st.floats(-15.0, 55.0)


def expected_blend(background: np.ndarray, distance: np.ndarray, half_width: float) -> np.ndarray:
    """The documented rule: coverage clip(half_width + 0.5 - distance, 0, 1) in 1/256 steps."""
    coverage = np.clip(half_width + 0.5 - distance, 0.0, 1.0)
    weight = np.floor(coverage * 256 + 0.5).astype(int)[..., None]
    old = background.astype(int)
    return old + (((np.round(COLOR).astype(int) - old) * weight + 128) >> 8)


def pixel_centres(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:height, 0:width].astype(float)
    return u, v


def check(image: np.ndarray, background: np.ndarray, distance: np.ndarray, half_width: float) -> None:
    expected = expected_blend(background, distance, half_width)
    difference = np.abs(image.astype(int) - expected)
    # Distances computed another way may round a weight differently: one level at most.
    assert difference.max() <= 1
    far = distance > half_width + 0.5 + 1e-9
    np.testing.assert_array_equal(image[far], background[far])  # nothing drawn beyond the shape, never clamped
    inside = distance < half_width - 0.5 - 1e-9
    np.testing.assert_array_equal(image[inside], np.broadcast_to(np.round(COLOR), image[inside].shape))


@given(coordinates, coordinates, coordinates, coordinates, st.floats(0.2, 5.0), st.integers(0, 2**32 - 1))
@example(0.0, 0.0, 0.0, 3.0836926821820486e-162, 1.0, 0)  # its squared length is a subnormal number
def test_line_coverage_is_the_distance_to_the_segment(x0, y0, x1, y1, width_px, seed):
    background = np.random.default_rng(seed).integers(0, 256, (40, 48, 3), dtype=np.uint8)
    image = background.copy()
    draw_line(image, (x0, y0), (x1, y1), width_px, COLOR)
    u, v = pixel_centres(40, 48)
    d = np.array([x1 - x0, y1 - y0])
    length2 = d @ d
    t = np.clip(((u - x0) * d[0] + (v - y0) * d[1]) / length2, 0, 1) if length2 > 0 else np.zeros_like(u)
    distance = np.hypot(u - (x0 + t * d[0]), v - (y0 + t * d[1]))
    check(image, background, distance, width_px / 2)


@given(coordinates, coordinates, st.floats(0.3, 9.0))
def test_disc_and_circle_coverage(x, y, radius):
    background = np.full((40, 48, 3), 90, dtype=np.uint8)
    u, v = pixel_centres(40, 48)
    image = background.copy()
    draw_disc(image, (x, y), radius, COLOR)
    check(image, background, np.hypot(u - x, v - y), radius)
    image = background.copy()
    draw_circle(image, (x, y), radius, 2.0, COLOR)
    check(image, background, np.abs(np.hypot(u - x, v - y) - radius), 1.0)


def test_fully_covered_pixels_take_the_colour_exactly():
    image = np.zeros((20, 20, 3), dtype=np.uint8)
    draw_line(image, (2.0, 10.0), (17.0, 10.0), 5.0, (10.4, 200.6, 255.0))
    np.testing.assert_array_equal(image[10, 5], [10, 201, 255])


def test_shapes_far_larger_than_the_image_fill_it_and_write_nothing_beside_it():
    # Radii and widths beyond the int64 range once squared or summed: pixel limits are clamped as floats before
    # they become integers (an out-of-range conversion once wrote outside the image).
    guarded = np.full((3 * 12, 17, 3), 7, dtype=np.uint8)
    image = guarded[12:24]  # rows of a larger array: C-contiguous, with 12 guard rows above and below
    for size in (1e300, 1.7e308, 1e20, 5e18):
        for draw, args in (
            (draw_disc, ((1.0, 2.0), size)),
            (draw_disc, ((-3e6, 5.0), size)),
            (draw_line, ((0.0, 5.0), (16.0, 5.0), size)),
            (draw_line, ((4.0, -2.0), (4.0, 30.0), size)),
        ):
            image[...] = 90
            draw(image, *args, COLOR)
            np.testing.assert_array_equal(image, np.broadcast_to(np.round(COLOR), image.shape))
            np.testing.assert_array_equal(guarded[:12], 7)
            np.testing.assert_array_equal(guarded[24:], 7)
