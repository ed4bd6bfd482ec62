"""Renders one frame of a motion .glb with Blender's own renderer, headless:

    blender -b --factory-startup --python scripts/blender/render_frame.py -- MOTION.glb OUT.png [--time T] [--size WxH] [--samples S]

Cycles on the CPU (Eevee and Workbench need an OpenGL context that a headless machine without a
GPU lacks). The scene: the imported motion at time T seconds (default: a third of its duration),
a grey floor under the body's lowest vertex, a sun and a sky, and a camera at the body's side and
a little in front that frames the body at that time to fill 80 % of the height.
"""
import math
import sys

import numpy

# Debian's Blender 3.4 glTF importer still calls numpy.bool, which numpy 1.24 removed.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) < 2:
        raise SystemExit("usage: blender -b --python render_frame.py -- MOTION.glb OUT.png [--time T] [--size WxH] [--samples S]")
    options = {"time": None, "size": "960x720", "samples": "32"}
    for key in options:
        if "--" + key in argv:
            options[key] = argv[argv.index("--" + key) + 1]
    width, height = (int(v) for v in options["size"].split("x"))
    return argv[0], argv[1], None if options["time"] is None else float(options["time"]), width, height, int(options["samples"])


def mesh_bounds(mesh_objects, scene, frames):
    """World-space min and max corners of the evaluated meshes over `frames`."""
    lo, hi = Vector((math.inf,) * 3), Vector((-math.inf,) * 3)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for frame in frames:
        scene.frame_set(int(frame), subframe=frame - int(frame))
        for obj in mesh_objects:
            evaluated = obj.evaluated_get(depsgraph)
            for v in evaluated.to_mesh().vertices:
                p = evaluated.matrix_world @ v.co
                lo = Vector(map(min, lo, p))
                hi = Vector(map(max, hi, p))
            evaluated.to_mesh_clear()
    return lo, hi


def stage(scene, lo, hi):
    """Floor, light and a camera framing the box lo..hi (Blender's Z up)."""
    centre, size = (lo + hi) / 2, hi - lo
    bpy.ops.mesh.primitive_plane_add(size=max(size.x, size.y) * 3 + 8, location=(centre.x, centre.y, lo.z))
    floor = bpy.context.object
    floor.data.materials.append(bpy.data.materials.new("floor"))
    floor.data.materials[0].diffuse_color = (0.35, 0.35, 0.37, 1)
    bpy.ops.object.light_add(type="SUN", rotation=(math.radians(40), 0, math.radians(30)))
    bpy.context.object.data.energy = 3
    world = bpy.data.worlds.new("sky")
    world.color = (0.25, 0.28, 0.32)
    scene.world = world
    camera_data = bpy.data.cameras.new("camera")
    camera_data.lens = 50
    camera = bpy.data.objects.new("camera", camera_data)
    scene.collection.objects.link(camera)
    scene.camera = camera
    # From the body's side (Blender's -Y is motionspace's +Z, the body's front at rest), 25° in
    # front of it and a little above, as close as lets every corner of the box project within 80 %
    # of the frame's height and 90 % of its width.
    aspect = scene.render.resolution_y / scene.render.resolution_x
    tan_h = math.tan(camera_data.angle / 2)  # the sensor fits the width
    tan_v = tan_h * aspect
    direction = Vector((math.cos(math.radians(25)), -math.sin(math.radians(25)), 0.15)).normalized()
    right = direction.cross(Vector((0, 0, 1))).normalized()
    up = right.cross(direction)
    distance = 0.0
    for corner in ((x, y, z) for x in (lo.x, hi.x) for y in (lo.y, hi.y) for z in (lo.z, hi.z)):
        v = Vector(corner) - centre
        towards = v.dot(direction)
        distance = max(distance, towards + abs(v.dot(right)) / (tan_h * 0.9), towards + abs(v.dot(up)) / (tan_v * 0.8))
    camera.location = centre + direction * distance
    camera.rotation_euler = (centre - camera.location).to_track_quat("-Z", "Y").to_euler()


def paint(mesh_objects):
    """A plain blue skin (motionspace's glb carries no material)."""
    skin = bpy.data.materials.new("skin")
    skin.diffuse_color = (0.22, 0.42, 0.75, 1)
    skin.use_nodes = True
    skin.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.22, 0.42, 0.75, 1)
    for obj in mesh_objects:
        obj.data.materials.clear()
        obj.data.materials.append(skin)


def main():
    path, out, time, width, height, samples = parse_args()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = width, height
    fps = scene.render.fps / scene.render.fps_base
    first, last = bpy.data.actions[0].frame_range
    meshes = [o for o in scene.objects if o.type == "MESH"]
    paint(meshes)
    frame = first + (time * fps if time is not None else (last - first) / 3)
    lo, hi = mesh_bounds(meshes, scene, [frame])
    stage(scene, lo, hi)
    scene.frame_set(int(frame), subframe=frame - int(frame))
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False  # Debian builds Blender without OpenImageDenoise
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


main()
