"""Episode recording and loading, dataset manifests, training windows."""

from tensegrity_mpc.data.episode import Episode, load_episode, save_episode
from tensegrity_mpc.data.manifest import DatasetManifest, read_manifest
from tensegrity_mpc.data.windows import TrajectoryDataset

__all__ = [
    "DatasetManifest",
    "Episode",
    "TrajectoryDataset",
    "load_episode",
    "read_manifest",
    "save_episode",
]
