"""
Checks of written figures by their pixels: each curve's colour covers a curve's worth of them.

A PNG signature or a file size says a figure was written, not what it shows. A curve drawn
across the axes leaves hundreds of pixels of its colour (near the line's centre, where
antialiasing leaves the colour as it is); a missing curve leaves at most its legend swatch (a
few dozen). So counting the pixels of each expected colour fails when a curve is missing or
drawn empty (all NaN), whatever else the figure holds.
"""

from matplotlib import colors as mcolors
from matplotlib import image as mimage
import numpy as np

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
# Per RGB channel (0-1): antialiased edges blend further, the line's centre stays this close.
COLOUR_TOLERANCE = 0.1


def colour_pixels(path, colour, tolerance=COLOUR_TOLERANCE):
    """Return how many pixels of the PNG at ``path`` are within ``tolerance`` of ``colour``."""
    with open(path, 'rb') as png:
        assert png.read(8) == PNG_SIGNATURE, f'{path} is not a PNG'
    image = mimage.imread(path)[..., :3]
    rgb = np.array(mcolors.to_rgb(colour))
    return int(np.count_nonzero(np.all(np.abs(image - rgb) <= tolerance, axis=-1)))


def assert_curves_drawn(path, colours, minimum, tolerance=COLOUR_TOLERANCE):
    """Assert that every colour of ``colours`` covers at least ``minimum`` pixels of ``path``."""
    counts = {colour: colour_pixels(path, colour, tolerance) for colour in colours}
    missing = {colour: count for colour, count in counts.items() if count < minimum}
    assert not missing, f'{path}: curves missing (pixels per colour {counts}, ' \
        f'a curve covers >= {minimum})'
    return counts


def line_colours(figure):
    """Return the colour (hex) of every line with data on every axis of ``figure``."""
    found = set()
    for axis in figure.axes:
        for line in axis.get_lines():
            y = np.asarray(line.get_ydata(), dtype=float)
            if len(y) > 2 and np.any(np.isfinite(y)):
                found.add(mcolors.to_hex(line.get_color()))
    return found
