"""World layer: pure-data arenas (cylinders, meshes, start, goal), generation, files, solvability.

``drone_nav.world.meshes`` (trimesh import/export) is not imported here, to keep this package's
import light; import it directly.
"""

from drone_nav.world.files import load_world, save_world
from drone_nav.world.generate import STYLES, default_world, generate
from drone_nav.world.layout import MeshObstacle, World, WorldError, WorldFileError
from drone_nav.world.solvable import is_solvable, path_length_lower_bound, shortest_path, way_back, widest_slack

__all__ = [
    "STYLES",
    "MeshObstacle",
    "World",
    "WorldError",
    "WorldFileError",
    "default_world",
    "generate",
    "is_solvable",
    "load_world",
    "path_length_lower_bound",
    "save_world",
    "shortest_path",
    "way_back",
    "widest_slack",
]
