"""Run by Blender (``blender -b --factory-startup --python blender_scene.py -- JOB.json``), never imported.

Builds the scene a job describes (see ``wildsmoke.io.blender.scene_job``): one volume object
per VDB sequence with a smoke material reading ``density``, the animated input camera, a top
light; writes what Blender itself reads back from the scene as JSON, renders the job's frames with
Cycles on the CPU (transparent film: the alpha is the smoke's opacity), then saves the .blend with
the sequences' paths relative to where it will be moved.
Imports only Blender's ``bpy``, ``mathutils`` and the standard library.
"""

import json
import math
import sys
import time

import bpy
from mathutils import Matrix, Vector


def smoke_material(name: str, extinction: float) -> bpy.types.Material:
    """Principled Volume of extinction ``extinction`` (1 / world unit) times the grid ``density``: the
    node's Density input scales its density attribute."""
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    volume = nodes.new("ShaderNodeVolumePrincipled")
    volume.inputs["Density"].default_value = extinction
    volume.inputs["Density Attribute"].default_value = "density"
    volume.inputs["Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(volume.outputs["Volume"], output.inputs["Volume"])
    return material


def add_volume(scene, entry: dict, material) -> bpy.types.Object:
    """A volume object reading the sequence ``entry['first_file']`` .. (``entry['files']`` files) from
    Blender frame ``entry['frame_start']``, rotated from the files' y up to Blender's z up."""
    volume = bpy.data.volumes.new(entry["name"])
    volume.filepath = entry["first_file"]
    volume.is_sequence = True
    volume.frame_start, volume.frame_duration, volume.sequence_mode = entry["frame_start"], entry["files"], "CLIP"
    volume.materials.append(material)
    obj = bpy.data.objects.new(entry["name"], volume)
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)  # y up -> z up
    collection = bpy.data.collections.new(entry["name"])
    scene.collection.children.link(collection)
    collection.objects.link(obj)
    obj.hide_render = not entry["render"]
    obj["video_frames_per_file"] = entry["frames_per_file"]  # a simulation stored every dt_frames video frames
    return obj


def add_camera(scene, cameras: list[dict]) -> bpy.types.Object:
    """The input camera: one keyframe a frame (Blender frame t+1 for asset frame t)."""
    data = bpy.data.cameras.new("input_camera")
    data.sensor_fit, data.sensor_width = "HORIZONTAL", cameras[0]["sensor_width_mm"]
    camera = bpy.data.objects.new("input_camera", data)
    camera.rotation_mode = "QUATERNION"
    scene.collection.objects.link(camera)
    scene.camera = camera
    previous = None
    for frame, entry in enumerate(cameras, start=1):
        camera.matrix_world = Matrix(entry["matrix_world"])
        if previous is not None and previous.dot(camera.rotation_quaternion) < 0:
            camera.rotation_quaternion.negate()  # the nearer of q and -q: no spin between keyframes
        previous = camera.rotation_quaternion.copy()
        data.lens, data.shift_x, data.shift_y = entry["lens_mm"], entry["shift_x"], entry["shift_y"]
        camera.keyframe_insert("location", frame=frame)
        camera.keyframe_insert("rotation_quaternion", frame=frame)
        for key in ("lens", "shift_x", "shift_y"):
            data.keyframe_insert(key, frame=frame)
    return camera


def inspect(scene, objects: list, camera) -> dict:
    """What Blender reads back: each volume's grids, voxel size and world bounding box at its first frame."""
    found = {"fps": scene.render.fps / scene.render.fps_base, "frame_start": scene.frame_start, "frame_end": scene.frame_end}
    found["volumes"] = {}
    for obj in objects:
        volume = obj.data
        scene.frame_set(volume.frame_start)
        volume.grids.load()
        grids = {grid.name: grid for grid in volume.grids}
        density = grids.get("density")
        if density is not None:
            density.load()
        corners = [obj.matrix_world @ Vector(corner) for corner in obj.bound_box]
        found["volumes"][obj.name] = {
            "grids": {name: grid.data_type for name, grid in grids.items()},
            "error": volume.grids.error_message,
            "voxel_size": [c.length for c in density.matrix_object.to_3x3().col] if density is not None else None,
            "bbox_world": [[min(c[i] for c in corners) for i in range(3)], [max(c[i] for c in corners) for i in range(3)]],
            "frame_start": volume.frame_start,
            "files": volume.frame_duration,
            "rendered": not obj.hide_render,
        }
    scene.frame_set(1)
    found["camera"] = {"lens_mm": camera.data.lens, "sensor_width_mm": camera.data.sensor_width}
    return found


def main(job: dict) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", job["samples"], False
    scene.render.threads_mode, scene.render.threads = "FIXED", job["threads"]
    scene.render.film_transparent = True
    scene.render.resolution_x, scene.render.resolution_y = job["render_size"]
    scene.render.resolution_percentage = 100
    scene.render.fps, scene.render.fps_base = job["fps_integer"], job["fps_base"]
    last = max(entry["frame_start"] + entry["files"] - 1 for entry in job["volumes"])
    scene.frame_start, scene.frame_end = 1, max(len(job["cameras"]), last)  # every sequence plays to its end
    scene.render.image_settings.file_format, scene.render.image_settings.color_mode = "PNG", "RGBA"
    scene.world = bpy.data.worlds.new("world")
    scene.world.color = (0.05, 0.05, 0.05)
    sun = bpy.data.objects.new("top_light", bpy.data.lights.new("top_light", "SUN"))
    sun.data.energy = 3.0
    scene.collection.objects.link(sun)  # default orientation: shining straight down (-z)
    material = smoke_material("smoke", job["extinction"])
    objects = [add_volume(scene, entry, material) for entry in job["volumes"]]
    camera = add_camera(scene, job["cameras"])
    found = inspect(scene, objects, camera)
    found["render_seconds"] = {}
    for frame in job["render_frames"]:
        scene.frame_set(frame)
        scene.render.filepath = f"{job['renders']}/frame_{frame:04d}.png"
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        found["render_seconds"][frame] = time.perf_counter() - start
    for obj, entry in zip(objects, job["volumes"]):
        obj.data.filepath = entry["saved_file"]  # relative to where the .blend will live ("//"), so results/ can move
    bpy.ops.wm.save_as_mainfile(filepath=job["blend"], relative_remap=False)
    with open(job["inspection"], "w") as out:
        json.dump(found, out, indent=1)


if __name__ == "__main__":
    with open(sys.argv[sys.argv.index("--") + 1]) as handle:
        main(json.load(handle))
