"""Renders bin scenes with Blender's Cycles: the out-of-style detection benchmark.

    python3.11 -m venv .venv-blender && .venv-blender/bin/pip install bpy==5.0.1
    .venv-blender/bin/python models/blender_bins.py --condition coins --scenes 12 --out models/eval/blender
    .venv-blender/bin/python models/blender_bins.py --condition washers --scenes 12 --out models/eval/blender

Another renderer than ours, never trained or tuned on: a path tracer (Cycles,
CPU, denoised) with Blender's own procedural textures, rigid-body physics
dropping the parts into a walled bin so they pile as real parts do, bevelled
nut meshes with threads as bump, coins with relief, a perspective camera
0.30-0.38 m above the bin with the ZED 2i's focal length at HD1080, and
softbox, spot and sky lighting drawn per scene. Everything is drawn from
`--seed`; a scene takes about a minute on two CPU cores.

Writes `<out>/<condition>/<seed>.png` (640x480 RGB) and `<seed>.json`, the
ground truth in the schema of `latentpick sim export`'s scenes/*.json:
each part's class, visible box, visible and silhouette pixels, whether it is
top-most (nothing lies over its face within the cup's reach, by rays
straight down), tilt, grasp point (top-face centre) in pixels and mm, and
graspable (a top-most nut at least 85 % visible, tilted at most 25 deg, as
src/sim/src/truth.rs defines it). Masks come from rasterising the evaluated
meshes through the render camera, not from the render.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

# Work in centimetres: Bullet is stable at this size (a nut is 1.3 units).
MM = 0.1
WIDTH, HEIGHT = 640, 480
FOCAL_PX = 1060.0  # the ZED 2i at HD1080, as src/sim/src/camera.rs
MIN_VISIBLE, MAX_TILT_DEG = 0.85, 25.0
BIN_MM = (230.0, 180.0)


def reset() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        bpy.ops.preferences.addon_enable(module="cycles")
    except Exception:  # noqa: BLE001 (already enabled in some builds)
        pass


def principled(name: str, color, metallic: float, roughness: float) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def add_bump(mat: bpy.types.Material, texture: str, scale: float, strength: float, mask_radius: float | None = None,
             wave_axis: str | None = None) -> None:
    """A procedural bump on `mat`: noise, voronoi or a wave along z (threads);
    with `mask_radius` (object units) only inside that radius of the z axis."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes["Principled BSDF"]
    coords = nodes.new("ShaderNodeTexCoord")
    if texture == "wave":
        tex = nodes.new("ShaderNodeTexWave")
        tex.wave_type = "BANDS"
        tex.bands_direction = wave_axis or "Z"
        tex.inputs["Scale"].default_value = scale
        tex.inputs["Distortion"].default_value = 0.0
    elif texture == "voronoi":
        tex = nodes.new("ShaderNodeTexVoronoi")
        tex.inputs["Scale"].default_value = scale
    else:
        tex = nodes.new("ShaderNodeTexNoise")
        tex.inputs["Scale"].default_value = scale
        tex.inputs["Detail"].default_value = 6.0
    links.new(coords.outputs["Object"], tex.inputs["Vector"])
    bump = nodes.new("ShaderNodeBump")
    height = tex.outputs["Distance"] if texture == "voronoi" else tex.outputs["Fac"]
    links.new(height, bump.inputs["Height"])
    if mask_radius is None:
        bump.inputs["Strength"].default_value = strength
    else:
        sep = nodes.new("ShaderNodeSeparateXYZ")
        links.new(coords.outputs["Object"], sep.inputs[0])
        sq = []
        for axis in ("X", "Y"):
            m = nodes.new("ShaderNodeMath")
            m.operation = "MULTIPLY"
            links.new(sep.outputs[axis], m.inputs[0])
            links.new(sep.outputs[axis], m.inputs[1])
            sq.append(m)
        r2 = nodes.new("ShaderNodeMath")
        r2.operation = "ADD"
        links.new(sq[0].outputs[0], r2.inputs[0])
        links.new(sq[1].outputs[0], r2.inputs[1])
        inside = nodes.new("ShaderNodeMath")
        inside.operation = "LESS_THAN"
        links.new(r2.outputs[0], inside.inputs[0])
        inside.inputs[1].default_value = mask_radius * mask_radius
        gain = nodes.new("ShaderNodeMath")
        gain.operation = "MULTIPLY"
        links.new(inside.outputs[0], gain.inputs[0])
        gain.inputs[1].default_value = strength
        links.new(gain.outputs[0], bump.inputs["Strength"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])


def vary_roughness(mat: bpy.types.Material, lo: float, hi: float, scale: float) -> None:
    """Roughness that wanders between lo and hi over the surface (wear, oil)."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    noise = nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = scale
    ramp = nodes.new("ShaderNodeMapRange")
    ramp.inputs["To Min"].default_value = lo
    ramp.inputs["To Max"].default_value = hi
    links.new(noise.outputs["Fac"], ramp.inputs["Value"])
    links.new(ramp.outputs["Result"], nodes["Principled BSDF"].inputs["Roughness"])


def ring_mesh(name: str, outer: list[tuple[float, float]], inner_radius: float, thickness: float,
              hole_segments: int = 32, bevel: float = 0.0) -> bpy.types.Object:
    """A prism of `outer` (polygon, cm) with a round hole, `thickness` cm, centred at the origin."""
    import bmesh

    bm = bmesh.new()
    half = thickness / 2.0
    n_out = len(outer)
    ring = [(inner_radius * math.cos(2 * math.pi * k / hole_segments),
             inner_radius * math.sin(2 * math.pi * k / hole_segments)) for k in range(hole_segments)]
    layers = {}
    for z, tag in ((half, "top"), (-half, "bottom")):
        layers[tag] = ([bm.verts.new((x, y, z)) for x, y in outer], [bm.verts.new((x, y, z)) for x, y in ring])
    # Faces: top and bottom annuli (as quads between the polygon and the circle), sides, bore.
    for tag, flip in (("top", False), ("bottom", True)):
        out_v, in_v = layers[tag]
        for k in range(hole_segments):
            a, b = in_v[k], in_v[(k + 1) % hole_segments]
            # The outer vertices facing this inner edge, in order.
            start = int(round(k * n_out / hole_segments))
            end = int(round((k + 1) * n_out / hole_segments))
            outer_run = [out_v[j % n_out] for j in range(start, end + 1)]
            verts = [a, b, *outer_run[::-1]]
            bm.faces.new(verts[::-1] if flip else verts)
    for ring_t, ring_b, outward in ((layers["top"][0], layers["bottom"][0], True),
                                    (layers["top"][1], layers["bottom"][1], False)):
        n = len(ring_t)
        for k in range(n):
            quad = [ring_t[k], ring_b[k], ring_b[(k + 1) % n], ring_t[(k + 1) % n]]
            bm.faces.new(quad[::-1] if outward else quad)
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-6)
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    if bevel > 0:
        rim = [e for e in bm.edges if all(math.hypot(v.co.x, v.co.y) > inner_radius * 1.2 for v in e.verts)
               and abs(e.verts[0].co.z - e.verts[1].co.z) < 1e-6]
        bmesh.ops.bevel(bm, geom=rim, offset=bevel, segments=1, affect="EDGES")
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    return obj


def hexagon(across_flats: float) -> list[tuple[float, float]]:
    r = across_flats / math.sqrt(3.0)
    return [(r * math.cos(math.pi / 6 + k * math.pi / 3), r * math.sin(math.pi / 6 + k * math.pi / 3)) for k in range(6)]


def circle(radius: float, n: int) -> list[tuple[float, float]]:
    return [(radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)) for k in range(n)]


def make_parts(rng: random.Random, condition: str, nuts: int) -> list[dict]:
    af = 13.0 * rng.uniform(0.96, 1.04)
    nut_spec = {"class": "nut", "af": af, "thickness": af * rng.uniform(0.46, 0.56), "hole": af * 0.52}
    steel = principled("steel", [rng.uniform(0.55, 0.8)] * 3, 1.0, 0.3)
    vary_roughness(steel, rng.uniform(0.15, 0.3), rng.uniform(0.35, 0.55), rng.uniform(2, 8))
    # Threads: bands along the axis, 8 per cm (M8's 1.25 mm pitch), on the bore only.
    add_bump(steel, "wave", 8.0, 0.6, mask_radius=nut_spec["hole"] * MM / 2 + 0.03)
    specs = [nut_spec] * nuts
    if condition == "coins":
        specs += [{"class": "coin", "diameter": 22.6, "thickness": 1.7}] * 2
    elif condition == "washers":
        specs += [{"class": "washer", "outer": 16.0, "inner": 8.4, "thickness": 1.6}] * max(3, nuts // 4)
    rng.shuffle(specs)
    coin_mat = principled("coin", rng.choice([(0.8, 0.8, 0.78), (0.8, 0.55, 0.3), (0.75, 0.4, 0.3)]), 1.0, 0.35)
    add_bump(coin_mat, "voronoi", rng.uniform(3, 6), 0.3)
    washer_mat = principled("washer", [rng.uniform(0.55, 0.8)] * 3, 1.0, rng.uniform(0.2, 0.45))
    parts = []
    for i, s in enumerate(specs):
        if s["class"] == "nut":
            obj = ring_mesh(f"part{i}", hexagon(s["af"] * MM), s["hole"] * MM / 2, s["thickness"] * MM, 32, 0.06)
            obj.data.materials.append(steel)
            radius = math.hypot(s["af"] / math.sqrt(3), s["thickness"] / 2)
        elif s["class"] == "coin":
            obj = ring_mesh(f"part{i}", circle(s["diameter"] * MM / 2, 64), 0.0001, s["thickness"] * MM, 8, 0.02)
            obj.data.materials.append(coin_mat)
            radius = math.hypot(s["diameter"] / 2, s["thickness"] / 2)
        else:
            obj = ring_mesh(f"part{i}", circle(s["outer"] * MM / 2, 48), s["inner"] * MM / 2, s["thickness"] * MM, 32)
            obj.data.materials.append(washer_mat)
            radius = math.hypot(s["outer"] / 2, s["thickness"] / 2)
        parts.append({"object": obj, "spec": s, "radius_mm": radius})
    return parts


def drop(rng: random.Random, parts: list[dict], frames: int) -> None:
    """Drops the parts one after another into the walled bin and lets them settle."""
    scene = bpy.context.scene
    bpy.ops.rigidbody.world_add()
    # Centimetre units: gravity of 981 cm/s^2, so parts fall and topple as real ones do.
    scene.gravity = (0.0, 0.0, -98.1)
    world = scene.rigidbody_world
    world.substeps_per_frame = 20
    world.solver_iterations = 30
    scene.frame_start, scene.frame_end = 1, frames
    world.point_cache.frame_end = frames
    w, h = BIN_MM[0] * MM, BIN_MM[1] * MM
    floor = bpy.data.objects["floor"]
    walls = [o for o in bpy.data.objects if o.name.startswith("wall")]
    for o in [floor, *walls]:
        bpy.context.view_layer.objects.active = o
        o.select_set(True)
        bpy.ops.rigidbody.object_add()
        o.rigid_body.type = "PASSIVE"
        o.rigid_body.friction = 0.8
        o.select_set(False)
    cluster = (rng.uniform(0.35, 0.65) * w, rng.uniform(0.35, 0.65) * h)
    for k, p in enumerate(parts):
        o = p["object"]
        if rng.random() < 0.5:
            x, y = rng.gauss(cluster[0], w / 6), rng.gauss(cluster[1], h / 6)
        else:
            x, y = rng.uniform(0.1 * w, 0.9 * w), rng.uniform(0.1 * h, 0.9 * h)
        o.location = (min(max(x, 0.06 * w), 0.94 * w), min(max(y, 0.06 * h), 0.94 * h), 1.0 + 0.45 * k)
        o.rotation_euler = (rng.uniform(0, math.pi), rng.uniform(0, math.pi), rng.uniform(0, 2 * math.pi))
        bpy.context.view_layer.objects.active = o
        o.select_set(True)
        bpy.ops.rigidbody.object_add()
        o.rigid_body.collision_shape = "CONVEX_HULL"
        o.rigid_body.mass = 0.005
        o.rigid_body.friction = 0.35
        o.rigid_body.restitution = 0.2
        o.rigid_body.collision_margin = 0.004
        o.rigid_body.linear_damping = 0.1
        o.rigid_body.angular_damping = 0.1
        o.select_set(False)
    for f in range(1, frames + 1):
        scene.frame_set(f)


def bin_and_floor(rng: random.Random) -> str:
    """The bin: a floor of one of four procedural materials and four walls."""
    w, h = BIN_MM[0] * MM, BIN_MM[1] * MM
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(w / 2, h / 2, 0.0))
    floor = bpy.context.active_object
    floor.name = "floor"
    floor.scale = (w * 1.6, h * 1.6, 1.0)
    family = rng.choice(["blue crate", "rubber mat", "galvanised sheet", "kraft paper"])
    if family == "blue crate":
        mat = principled("floor", (rng.uniform(0.02, 0.1), rng.uniform(0.1, 0.25), rng.uniform(0.35, 0.6)), 0.0, 0.45)
        add_bump(mat, "noise", rng.uniform(20, 60), 0.15)
    elif family == "rubber mat":
        mat = principled("floor", [rng.uniform(0.02, 0.06)] * 3, 0.0, 0.75)
        add_bump(mat, "voronoi", rng.uniform(3, 8), 0.4)
    elif family == "galvanised sheet":
        mat = principled("floor", [rng.uniform(0.45, 0.65)] * 3, 1.0, 0.35)
        vary_roughness(mat, 0.2, 0.5, rng.uniform(0.5, 2.0))
        add_bump(mat, "voronoi", rng.uniform(0.5, 1.5), 0.1)
    else:
        mat = principled("floor", (rng.uniform(0.35, 0.5), rng.uniform(0.22, 0.32), rng.uniform(0.1, 0.18)), 0.0, 0.8)
        add_bump(mat, "noise", rng.uniform(30, 80), 0.08)
    floor.data.materials.append(mat)
    wall_mat = principled("wall", mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value[:3], 0.0, 0.5)
    for k, (x, y, sx, sy) in enumerate([(w / 2, -0.5, w + 2, 1), (w / 2, h + 0.5, w + 2, 1),
                                        (-0.5, h / 2, 1, h + 2), (w + 0.5, h / 2, 1, h + 2)]):
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=(x, y, 3.0))
        wall = bpy.context.active_object
        wall.name = f"wall{k}"
        wall.scale = (sx, sy, 6.0)
        wall.data.materials.append(wall_mat)
    return family


def lights(rng: random.Random) -> str:
    scene = bpy.context.scene
    world = bpy.data.worlds.new("world")
    scene.world = world
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    sky.sky_type = rng.choice(["PREETHAM", "HOSEK_WILKIE"])
    sky.sun_direction = Vector((rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 1.0))).normalized()
    sky.turbidity = rng.uniform(2.0, 6.0)
    world.node_tree.links.new(sky.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = rng.uniform(0.05, 0.3)
    scene.view_settings.exposure = rng.uniform(-0.5, 1.0)
    w, h = BIN_MM[0] * MM, BIN_MM[1] * MM
    kind = rng.choice(["softbox", "softbox and spot", "two panels"])
    def area(size: float, power: float, elevation: float, azimuth: float, dist: float):
        bpy.ops.object.light_add(type="AREA")
        light = bpy.context.active_object
        light.data.size = size
        light.data.energy = power
        d = Vector((math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)))
        light.location = Vector((w / 2, h / 2, 0)) + d * dist
        light.rotation_euler = (-d).to_track_quat("-Z", "Y").to_euler()
        light.data.color = [rng.uniform(0.85, 1.0) for _ in range(3)]
    area(rng.uniform(20, 50), rng.uniform(30000, 90000), rng.uniform(0.9, 1.5), rng.uniform(0, 2 * math.pi), 60)
    if kind == "softbox and spot":
        bpy.ops.object.light_add(type="SPOT")
        spot = bpy.context.active_object
        elevation, azimuth = rng.uniform(0.5, 1.0), rng.uniform(0, 2 * math.pi)
        d = Vector((math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)))
        spot.location = Vector((w / 2, h / 2, 0)) + d * 70
        spot.rotation_euler = (-d).to_track_quat("-Z", "Y").to_euler()
        spot.data.energy = rng.uniform(100000, 300000)
        spot.data.spot_size = 1.0
        spot.data.shadow_soft_size = rng.uniform(0.2, 3.0)
    elif kind == "two panels":
        area(rng.uniform(10, 30), rng.uniform(15000, 45000), rng.uniform(0.6, 1.2), rng.uniform(0, 2 * math.pi), 50)
    return kind


def camera(rng: random.Random) -> dict:
    scene = bpy.context.scene
    w, h = BIN_MM[0] * MM, BIN_MM[1] * MM
    cam_data = bpy.data.cameras.new("camera")
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = 36.0
    focal_px = FOCAL_PX * rng.uniform(0.95, 1.05)
    cam_data.lens = focal_px / WIDTH * 36.0
    cam_data.shift_x = rng.uniform(-0.12, 0.12)
    cam_data.shift_y = rng.uniform(-0.08, 0.08)
    cam = bpy.data.objects.new("camera", cam_data)
    bpy.context.collection.objects.link(cam)
    height = rng.uniform(300, 380) * MM
    tilt, axis = math.radians(rng.uniform(0, 4)), rng.uniform(0, 2 * math.pi)
    # Blender's unrotated camera looks down -z with image right along +x and
    # image up along +y; tilt it a little about a horizontal axis.
    rot = Matrix.Rotation(tilt, 3, Vector((math.cos(axis), math.sin(axis), 0)))
    cam.matrix_world = Matrix.Translation((0, 0, 0)) @ rot.to_4x4()
    # Put the camera so the principal ray hits the bin's centre.
    forward = rot @ Vector((0, 0, -1))
    t = height / -forward.z
    cam.location = Vector((w / 2, h / 2, 0)) - forward * t
    scene.camera = cam
    return {"object": cam, "focal_px": focal_px}


def intrinsics(cam: bpy.types.Object) -> tuple[float, float, float]:
    d = cam.data
    fx = d.lens / d.sensor_width * WIDTH
    big = max(WIDTH, HEIGHT)
    cx = WIDTH / 2 - d.shift_x * big
    cy = HEIGHT / 2 + d.shift_y * big
    return fx, cx, cy


def project(cam: bpy.types.Object, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) to pixels (N, 2) and depths (N,) along the optical axis."""
    fx, cx, cy = intrinsics(cam)
    inv = np.array(cam.matrix_world.inverted())
    p = points @ inv[:3, :3].T + inv[:3, 3]
    depth = -p[:, 2]
    u = cx + fx * p[:, 0] / depth
    v = cy - fx * p[:, 1] / depth
    return np.stack([u, v], axis=1), depth


def rasterise(cam: bpy.types.Object, objects: list[bpy.types.Object]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Id buffer (-1 where no part) and each object's own silhouette mask."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    fx, cx, cy = intrinsics(cam)
    cam_inv = np.array(cam.matrix_world.inverted())
    zbuf = np.full((HEIGHT, WIDTH), np.inf)
    ids = np.full((HEIGHT, WIDTH), -1, dtype=np.int32)
    masks = []
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH]
    # Ray direction per pixel in camera space (z forward = -Z).
    rays = np.stack([(xs + 0.5 - cx) / fx, -(ys + 0.5 - cy) / fx, -np.ones_like(xs, dtype=float)], axis=-1)
    for k, obj in enumerate(objects):
        ev = obj.evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        mesh.calc_loop_triangles()
        verts = np.array([ev.matrix_world @ v.co for v in mesh.vertices])
        cam_pts = verts @ cam_inv[:3, :3].T + cam_inv[:3, 3]
        tris = np.array([t.vertices[:] for t in mesh.loop_triangles])
        ev.to_mesh_clear()
        own = np.full((HEIGHT, WIDTH), np.inf)
        pix, _ = project(cam, verts)
        for tri in tris:
            a, b, c = cam_pts[tri]
            uv = pix[tri]
            x0, x1 = int(max(0, math.floor(uv[:, 0].min()))), int(min(WIDTH, math.ceil(uv[:, 0].max()) + 1))
            y0, y1 = int(max(0, math.floor(uv[:, 1].min()))), int(min(HEIGHT, math.ceil(uv[:, 1].max()) + 1))
            if x0 >= x1 or y0 >= y1:
                continue
            r = rays[y0:y1, x0:x1]
            # Moller-Trumbore in camera space, origin at the camera.
            e1, e2 = b - a, c - a
            pvec = np.cross(r, e2)
            det = pvec @ e1
            ok = np.abs(det) > 1e-12
            inv_det = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tvec = -a
            u = (pvec @ tvec) * inv_det
            qvec = np.cross(tvec, e1)
            v = (r * qvec).sum(-1) * inv_det
            t = (qvec @ e2) * inv_det
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
            block = own[y0:y1, x0:x1]
            np.minimum(block, np.where(hit, t, np.inf), out=block)
        masks.append(np.isfinite(own))
        nearer = own < zbuf
        zbuf = np.where(nearer, own, zbuf)
        ids = np.where(nearer, k, ids)
    return ids, masks


def top_face(obj: bpy.types.Object, thickness_mm: float) -> tuple[Vector, float]:
    """The centre of the upward face (world, cm) and the tilt of the axis (deg)."""
    axis = obj.matrix_world.to_3x3() @ Vector((0, 0, 1))
    axis.normalize()
    if axis.z < 0:
        axis = -axis
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, axis.z))))
    return obj.matrix_world.translation + axis * (thickness_mm * MM / 2), tilt


def covered(obj: bpy.types.Object, centre: Vector, reach_mm: float, part_names: set[str]) -> bool:
    """Whether another part lies over `obj`'s face within `reach_mm` of `centre`, looking straight down."""
    scene = bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    inv = obj.matrix_world.inverted()
    step = 0.4 * MM
    n = int(reach_mm * MM / step)
    for j in range(-n, n + 1):
        for i in range(-n, n + 1):
            dx, dy = i * step, j * step
            if math.hypot(dx, dy) > reach_mm * MM:
                continue
            origin = Vector((centre.x + dx, centre.y + dy, centre.z + 8.0))
            down = Vector((0, 0, -1))
            # Is this part under the point at all?
            lo, ld = inv @ origin, (inv.to_3x3() @ down).normalized()
            own, *_ = obj.ray_cast(lo, ld)
            if not own:
                continue
            hit, _, _, _, first, _ = scene.ray_cast(depsgraph, origin, down)
            if hit and first is not None and first.name != obj.name and first.name in part_names:
                return True
    return False


def render_scene(condition: str, seed: int, out: Path, samples: int) -> dict:
    rng = random.Random(f"{condition}-{seed}")
    reset()
    scene = bpy.context.scene
    scene.unit_settings.system = "METRIC"
    family = bin_and_floor(rng)
    nuts = rng.randint(16, 25)
    parts = make_parts(rng, condition, nuts)
    started = time.time()
    drop(rng, parts, frames=110)
    lighting = lights(rng)
    cam = camera(rng)["object"]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = True
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.dither_intensity = 1.0
    out.mkdir(parents=True, exist_ok=True)
    scene.render.filepath = str(out / f"{seed:04d}.png")
    physics_s = time.time() - started
    bpy.ops.render.render(write_still=True)
    render_s = time.time() - started - physics_s

    objects = [p["object"] for p in parts]
    ids, masks = rasterise(cam, objects)
    names = {o.name for o in objects}
    fx, cx, cy = intrinsics(cam)
    truth = []
    for k, p in enumerate(parts):
        obj, spec = p["object"], p["spec"]
        visible = int((ids == k).sum())
        silhouette = int(masks[k].sum())
        ys, xs = np.nonzero(ids == k)
        box = [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1] if visible else None
        top, tilt = top_face(obj, spec["thickness"])
        (gpx,), _ = project(cam, np.array([tuple(top)]))
        fraction = visible / silhouette if silhouette else 0.0
        top_most = bool(visible > 0 and not covered(obj, top, p["radius_mm"] * 0.8, names))
        inside = bool(0 <= gpx[0] < WIDTH and 0 <= gpx[1] < HEIGHT)
        truth.append({
            "index": k, "class": spec["class"],
            "position_mm": [c / MM for c in obj.matrix_world.translation],
            "tilt_deg": tilt,
            "visible_box_xyxy": box, "visible_pixels": visible, "silhouette_pixels": silhouette,
            "visible_fraction": fraction, "top_most": top_most,
            "grasp_px": [float(gpx[0]), float(gpx[1])], "grasp_mm": [c / MM for c in top],
            "graspable": bool(spec["class"] == "nut" and top_most and fraction >= MIN_VISIBLE and tilt <= MAX_TILT_DEG)
            and inside,
        })
    cam_z = cam.matrix_world.translation.z / MM
    record = {
        "preset": condition, "style": "blender", "seed": seed, "width": WIDTH, "height": HEIGHT,
        "pixels_per_mm": fx / cam_z,
        "camera": {"model": "pinhole", "fx": fx, "fy": fx, "cx": cx, "cy": cy, "k1": 0.0, "k2": 0.0,
                   "position_mm": [c / MM for c in cam.matrix_world.translation],
                   "height_mm": cam_z},
        "floor": family, "lighting": lighting, "samples": samples,
        "physics_seconds": round(physics_s, 1), "render_seconds": round(render_s, 1),
        "parts": truth,
    }
    (out / f"{seed:04d}.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--condition", choices=["coins", "washers", "nuts"], required=True)
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument("--samples", type=int, default=32, help="Cycles samples per pixel (denoised)")
    parser.add_argument("--out", type=Path, default=Path("models/eval/blender"))
    args = parser.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None)
    for seed in range(args.seed, args.seed + args.scenes):
        t = time.time()
        r = render_scene(args.condition, seed, args.out / args.condition, args.samples)
        g = sum(p["graspable"] for p in r["parts"])
        print(f"{args.condition} {seed}: {len(r['parts'])} parts, {g} graspable, {r['floor']}, "
              f"{r['lighting']}, {time.time() - t:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
