"""Grasp datasets (Jacquard, Cornell, gflab's synthetic data) and their splits; open them with :func:`make_dataset`.

Only numpy at import time: torch and the dataset readers load when a dataset is opened.
"""

from gflab.data.factory import DatasetConfig, DatasetSplits, Subset, make_dataset

__all__ = ["DatasetConfig", "DatasetSplits", "Subset", "make_dataset"]
