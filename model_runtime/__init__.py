"""SceneScript's runtime: the scene language, point clouds, geometry and the model.

Pure Python + numpy; importable without Blender and without torch.
"""

__version__ = "0.1.0"
