"""
Checks of written figures by their pixels: each curve's colour covers a curve's worth of them.

A PNG signature or a file size says a figure was written, not what it shows. A curve drawn
across the axes leaves hundreds of pixels of its colour (near the line's centre, where
antialiasing leaves the colour as it is); a missing curve leaves at most its legend swatch (a
few dozen). So counting the pixels of each expected colour fails when a curve is missing or
drawn empty (all NaN), whatever else the figure holds.
"""

import math

from matplotlib import colors as mcolors
from matplotlib import image as mimage
import numpy as np

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
# Per RGB channel (0-1): antialiased edges blend further, the line's centre stays this close.
COLOUR_TOLERANCE = 0.1


def colour_pixels(path, colour, tolerance=COLOUR_TOLERANCE, box=None):
    """
    Return how many pixels of the PNG at ``path`` are within ``tolerance`` of ``colour``.

    ``box`` (rows, columns: two (start, stop) pairs, as :func:`axis_box` returns) counts only
    that part of the image.
    """
    with open(path, 'rb') as png:
        assert png.read(8) == PNG_SIGNATURE, f'{path} is not a PNG'
    image = mimage.imread(path)[..., :3]
    if box is not None:
        (row_start, row_stop), (column_start, column_stop) = box
        image = image[row_start:row_stop, column_start:column_stop]
    rgb = np.array(mcolors.to_rgb(colour))
    return int(np.count_nonzero(np.all(np.abs(image - rgb) <= tolerance, axis=-1)))


def axis_box(axis):
    """
    Return the pixels (rows, columns) of ``axis`` in its figure's last saved PNG.

    For figures with several axes of the same colours: each axis's curves are counted apart.
    Valid for a PNG written at the figure's own dpi (plotting.save's default).
    """
    extent = axis.get_window_extent()
    height = axis.figure.bbox.height
    return ((int(height - extent.y1), int(math.ceil(height - extent.y0))),
            (int(extent.x0), int(math.ceil(extent.x1))))


def assert_curves_drawn(path, colours, minimum, tolerance=COLOUR_TOLERANCE, box=None):
    """Assert that every colour of ``colours`` covers at least ``minimum`` pixels of ``path``."""
    counts = {colour: colour_pixels(path, colour, tolerance, box) for colour in colours}
    missing = {colour: count for colour, count in counts.items() if count < minimum}
    where = f' in {box}' if box is not None else ''
    assert not missing, f'{path}: curves missing{where} (pixels per colour {counts}, ' \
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
