"""Importing scans: real files in, a point-cloud object out (points in viewport and render)."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest

from model_runtime import language
from model_runtime.pointcloud import read_cloud, write_ply
from test_build import scene_state

REAL = Path("/work/shared/samples/real")
PCD = REAL / "pcl_room_scan1.pcd"
ARIA = REAL / "aria_mps_sample_semidense_points.csv.gz"


def import_cloud(path):
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        return bpy.ops.scenescript.import_pointcloud(filepath=str(path))


def positions(obj) -> np.ndarray:
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def evaluated_geometry(obj):
    """The object's evaluated geometry set; keep it alive while using its .pointcloud."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return obj.evaluated_get(depsgraph).evaluated_geometry()


def srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


@pytest.fixture
def coloured_ply(tmp_path):
    rng = np.random.default_rng(7)
    xyz = rng.uniform(-2, 2, (2000, 3)).astype(np.float32)
    colors = rng.integers(0, 256, (2000, 3)) / 255.0
    return write_ply(tmp_path / "scan.ply", xyz, colors), xyz, colors


def test_coloured_ply_becomes_points_with_a_colour_attribute(empty_scene, coloured_ply):
    path, xyz, colors = coloured_ply
    assert import_cloud(path) == {"FINISHED"}
    obj = bpy.context.scene.scenescript.point_cloud
    assert obj is not None and obj.name == "scan" and bpy.context.view_layer.objects.active == obj
    mesh = obj.data
    assert (len(mesh.vertices), len(mesh.edges), len(mesh.polygons)) == (2000, 0, 0)
    np.testing.assert_array_equal(positions(obj), xyz)
    attr = mesh.color_attributes["Col"]
    assert (attr.data_type, attr.domain) == ("FLOAT_COLOR", "POINT")
    rgba = np.empty(2000 * 4, np.float32)
    attr.data.foreach_get("color", rgba)
    np.testing.assert_allclose(rgba.reshape(-1, 4)[:, :3], srgb_to_linear(colors), atol=1e-5)
    # Shown as points: the evaluated geometry is a point cloud carrying colour and material.
    geometry = evaluated_geometry(obj)
    points = geometry.pointcloud
    assert points is not None and len(points.points) == 2000
    assert "Col" in points.attributes
    assert [m.name for m in points.materials] == ["SceneScript Points"]
    material = points.materials[0]
    readers = [n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeAttribute"]
    assert [n.attribute_name for n in readers] == ["Col"]


def test_point_size_sets_the_radius(empty_scene, coloured_ply):
    import_cloud(coloured_ply[0])
    settings = bpy.context.scene.scenescript
    settings.point_size = 0.05
    radius = np.empty(2000, np.float32)
    geometry = evaluated_geometry(settings.point_cloud)
    geometry.pointcloud.attributes["radius"].data.foreach_get("value", radius)
    np.testing.assert_allclose(radius, 0.05, rtol=1e-6)


def test_cloud_renders_as_coloured_points(empty_scene, tmp_path):
    # A wall of pure red points in front of a camera, on a white world.
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 60), np.linspace(-1, 1, 60)), -1).reshape(-1, 2)
    xyz = np.column_stack([grid[:, 0], np.zeros(len(grid)), grid[:, 1]]).astype(np.float32)
    colors = np.tile([1.0, 0.0, 0.0], (len(xyz), 1))
    import_cloud(write_ply(tmp_path / "red.ply", xyz, colors))
    scene = bpy.context.scene
    scene.scenescript.point_size = 0.03
    scene.world = bpy.data.worlds.new("white")
    scene.world.color = (1.0, 1.0, 1.0)
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    camera.location, camera.rotation_euler = (0.0, -4.0, 0.0), (np.pi / 2, 0.0, 0.0)
    scene.camera = camera
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples = "CPU", 1
    scene.render.resolution_x = scene.render.resolution_y = 24
    scene.render.filepath = str(tmp_path / "render.png")
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(scene.render.filepath)
    pixels = np.array(image.pixels[:]).reshape(-1, 4)
    centre = pixels.reshape(24, 24, 4)[8:16, 8:16].reshape(-1, 4)
    assert (centre[:, 0] > 2 * centre[:, 1] + 0.05).mean() > 0.8, "the points are not in the render"


def test_real_pcd_scan(empty_scene):
    assert import_cloud(PCD) == {"FINISHED"}
    cloud = read_cloud(PCD)
    obj = bpy.context.scene.scenescript.point_cloud
    np.testing.assert_array_equal(positions(obj), cloud.xyz)
    geometry = evaluated_geometry(obj)
    assert len(geometry.pointcloud.points) == len(cloud.xyz) > 100_000
    assert [m.name for m in geometry.pointcloud.materials] == ["SceneScript Points (no colour)"]


def test_real_aria_semidense_points_with_confidence(empty_scene, capfd):
    assert import_cloud(ARIA) == {"FINISHED"}
    cloud = read_cloud(ARIA)
    obj = bpy.context.scene.scenescript.point_cloud
    assert obj.name == "aria_mps_sample_semidense_points"
    assert len(obj.data.vertices) == len(cloud.xyz)
    if cloud.confidence is not None:
        conf = np.empty(len(cloud.xyz), np.float32)
        obj.data.attributes["confidence"].data.foreach_get("value", conf)
        np.testing.assert_array_equal(conf, cloud.confidence)
    out = capfd.readouterr().out
    for warning in cloud.warnings:  # e.g. low-confidence points dropped: the user is told
        assert warning in out


def test_the_formats_up_axis_goes_to_reconstruct_while_the_cloud_stands(empty_scene, coloured_ply):
    """An Aria file's z is up by its format: Reconstruct uses it instead of guessing from
    the extents — until the artist turns the object over, when the points decide again.
    A PLY says nothing of its up axis."""
    from scenescript_addon.reconstruct import cloud_up

    assert import_cloud(ARIA) == {"FINISHED"}
    obj = bpy.context.scene.scenescript.point_cloud
    assert obj["scenescript_up"] == "z" and cloud_up(obj) == "z"
    obj.rotation_euler = (0.0, 0.0, 0.7)  # turned about z: still standing
    obj.location = (3.0, -2.0, 1.0)
    bpy.context.view_layer.update()
    assert cloud_up(obj) == "z"
    obj.rotation_euler = (1.5708, 0.0, 0.0)  # laid on its side
    bpy.context.view_layer.update()
    assert cloud_up(obj) == "auto"
    assert cloud_up(obj, "y") == "y"  # the artist's choice in the panel stands over both
    assert import_cloud(coloured_ply[0]) == {"FINISHED"}
    ply = bpy.context.scene.scenescript.point_cloud
    assert "scenescript_up" not in ply and cloud_up(ply) == "auto"


def test_nan_rows_are_dropped_with_a_warning(empty_scene, tmp_path, capfd):
    path = tmp_path / "holes.xyz"
    path.write_text("0 0 0\n1 nan 1\n2 2 2\ninf 3 3\n4 4 4\n")
    assert import_cloud(path) == {"FINISHED"}
    obj = bpy.context.scene.scenescript.point_cloud
    np.testing.assert_array_equal(positions(obj), [[0, 0, 0], [2, 2, 2], [4, 4, 4]])
    assert "2 rows with NaN/inf dropped" in capfd.readouterr().out


@pytest.mark.parametrize("name, content", [
    ("truncated.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n"
                      b"property float y\nproperty float z\nend_header\n\x00\x00"),
    ("garbage.pcd", b"\x89PNG not a point cloud at all"),
    ("empty.xyz", b""),
    ("scan.obj", b"v 0 0 0\n"),
])
def test_a_bad_file_is_one_line_error_and_the_scene_is_untouched(empty_scene, tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    before = scene_state()
    with pytest.raises(RuntimeError) as failure:
        import_cloud(path)
    message = str(failure.value).strip()
    assert name in message and "Traceback" not in message and len(message.splitlines()) == 1
    assert scene_state() == before and bpy.context.scene.scenescript.point_cloud is None


# ---------------------------------------------------------------------------------
# .txt is a cloud format and the script's format: the importer tells them apart.


def drop_files(*paths):
    """What dropping files on the viewport runs: the FileHandler's operator with directory + files."""
    with bpy.context.temp_override(scene=bpy.context.scene, view_layer=bpy.context.view_layer):
        return bpy.ops.scenescript.import_pointcloud(directory=str(paths[0].parent),
                                                     files=[{"name": p.name} for p in paths])


def room_collections():
    return [c for c in bpy.data.collections if c.scenescript_room.is_room]


def test_dropped_script_txt_becomes_the_script_and_is_built(empty_scene, tmp_path, two_rooms):
    path = tmp_path / "flat.txt"
    path.write_text(two_rooms)
    assert drop_files(path) == {"FINISHED"}
    settings = bpy.context.scene.scenescript
    assert settings.text is not None and settings.text.as_string() == two_rooms
    assert settings.point_cloud is None
    (room,) = room_collections()
    assert room.scenescript_room.text_name == settings.text.name
    walls = [o for o in room.objects if o.scenescript.kind == "WALL"]
    assert len(walls) == len(language.parse(two_rooms).walls)


def test_dropped_script_with_a_bad_line_is_loaded_but_not_built(empty_scene, tmp_path, two_rooms, capfd):
    path = tmp_path / "typo.txt"
    path.write_text(two_rooms.replace("make_window", "make_windw"))
    assert import_cloud(path) == {"FINISHED"}  # the script is loaded, to be fixed in the Text Editor
    assert bpy.context.scene.scenescript.text.as_string() == path.read_text()
    assert not room_collections() and not any(o.type == "MESH" for o in bpy.data.objects)
    assert "make_windw" in capfd.readouterr().out  # the user is told which line is wrong


def test_xyz_txt_is_still_a_cloud(empty_scene, tmp_path):
    path = tmp_path / "scan.txt"
    xyz = np.random.default_rng(3).uniform(-1, 1, (500, 3)).astype(np.float32)
    np.savetxt(path, xyz, header="x y z", fmt="%.6f")
    assert drop_files(path) == {"FINISHED"}
    settings = bpy.context.scene.scenescript
    assert settings.text is None and not room_collections()
    np.testing.assert_allclose(positions(settings.point_cloud), xyz, atol=1e-6)


def test_a_script_and_a_cloud_dropped_together(empty_scene, tmp_path, two_rooms):
    script, cloud = tmp_path / "rooms.txt", tmp_path / "scan.xyz"
    script.write_text(two_rooms)
    cloud.write_text("0 0 0\n1 1 1\n2 2 2\n")
    assert drop_files(script, cloud) == {"FINISHED"}
    settings = bpy.context.scene.scenescript
    assert settings.text.name == "rooms.txt" and len(room_collections()) == 1
    assert len(settings.point_cloud.data.vertices) == 3
