"""Videos of solved motions: ``animate(scenario, solution, 'motion.gif')``."""

from .api import Animation, animate
from .options import BACKENDS, FORMATS, AnimationOptions

__all__ = ["Animation", "AnimationOptions", "BACKENDS", "FORMATS", "animate"]
