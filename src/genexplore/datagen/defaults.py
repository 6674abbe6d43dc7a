"""The default data set's size: the numbers :class:`genexplore.datagen.generate.DatasetConfig`
starts from and ``genexplore dataset generate --help`` states.

They live in this module of plain constants rather than beside the config class because
:mod:`genexplore.datagen.generate` imports the lidar and the bounce walk, that is numba and
scipy, and ``genexplore --help`` must not load either; the config class and the command line
read the same names here, so a help text cannot go stale.  The default set is small (20 + 5
maps, about 2,000 snapshots) so that a demo or a test makes it in minutes;
:meth:`~genexplore.datagen.generate.DatasetConfig.paper_scale` is the paper's.
"""

from __future__ import annotations

#: Seed of the default data set.
DEFAULT_SEED = 0
#: Maps and bounce-walk rollouts per map of the default ``train`` split.
DEFAULT_TRAIN_MAPS = 20
DEFAULT_TRAIN_ROLLOUTS = 10
#: Maps and rollouts per map of the default ``test`` split.
DEFAULT_TEST_MAPS = 5
DEFAULT_TEST_ROLLOUTS = 3
