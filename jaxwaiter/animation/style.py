"""Colours shared by the renderers."""

CUP_RGBA = ((0.12, 0.47, 0.71, 1.0), (0.17, 0.63, 0.17, 1.0), (0.84, 0.15, 0.16, 1.0), (0.58, 0.4, 0.74, 1.0), (0.55, 0.34, 0.29, 1.0))
"""Colours of the cups, in turn (matplotlib's blue, green, red, purple, brown; the joints are orange)."""

OBSTACLE_RGBA = (0.78, 0.45, 0.32, 0.55)
"""Colour of the static obstacles (a translucent terracotta: the arm stays visible behind them)."""
