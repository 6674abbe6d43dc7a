"""``genexplore.env``: the name under which the environment is documented and registered.

The environment lives in :mod:`genexplore.interfaces.env`; importing either module registers
the Gymnasium id ``genexplore/Explore-v0``.
"""

from genexplore.interfaces.env import *  # noqa: F401,F403
from genexplore.interfaces.env import __all__  # noqa: F401
