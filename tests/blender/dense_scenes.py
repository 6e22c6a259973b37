"""Dense scenes for the speed benchmarks (bench/dense_interior.py), built with bpy alone as
tests/blender/scenes.py's are: ``build_<name>(resolution)`` clears the scene, builds it and
returns an ``info`` dict (its triangle count).

The hall is the interior issue 16 asks for: about 250k triangles of columns, arches, a barrel
vault, walls with windows and a floor, lit by one sun through the windows of one side.
"""

import math

import bpy
import numpy as np

import scenes


def _grid_mesh(name, points, material):
    """A mesh of the (rows, cols, 3) grid of points, each cell two triangles; returns it."""
    rows, cols = points.shape[:2]
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return _mesh(name, points.reshape(-1, 3), faces, material)


def _mesh(name, vertices, faces, material):
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.asarray(vertices, dtype=np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(faces), 3, dtype=np.int32))
    mesh.update()
    mesh.validate()
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _plane(name, origin, u, v, nu, nv, material, keep=None):
    """A grid over origin + s u + t v (s, t in [0, 1]) of nu x nv cells; `keep(s, t)` (cell
    centres) drops the cells it returns False for (a wall's windows)."""
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    S, T = np.meshgrid(s, t, indexing="ij")
    pts = np.asarray(origin) + S[..., None] * np.asarray(u) + T[..., None] * np.asarray(v)
    if keep is None:
        return _grid_mesh(name, pts, material)
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    sc, tc = (S[:-1, :-1] + S[1:, 1:]) / 2, (T[:-1, :-1] + T[1:, 1:]) / 2
    mask = keep(sc, tc)
    a, b, c, d = idx[:-1, :-1][mask], idx[1:, :-1][mask], idx[1:, 1:][mask], idx[:-1, 1:][mask]
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])
    return _mesh(name, pts.reshape(-1, 3), faces, material)


def _column(name, x, y, radius, height, segments, rings, material):
    phi = np.linspace(0.0, 2 * math.pi, segments + 1)
    z = np.linspace(0.0, height, rings + 1)
    P, Z = np.meshgrid(phi, z, indexing="ij")
    # A fluted shaft: the radius ripples with 16 flutes, so the triangles are not flat strips.
    r = radius * (1.0 + 0.04 * np.cos(16 * P))
    pts = np.stack([x + r * np.cos(P), y + r * np.sin(P), Z], -1)
    return _grid_mesh(name, pts, material)


def _arch(name, x0, x1, y, z, tube, segments, sides, material):
    """A half torus from column top (x0, y, z) to (x1, y, z), its tube `tube` thick."""
    R, cx = (x1 - x0) / 2, (x0 + x1) / 2
    a = np.linspace(0.0, math.pi, segments + 1)
    b = np.linspace(0.0, 2 * math.pi, sides + 1)
    A, B = np.meshgrid(a, b, indexing="ij")
    rr = R + tube * np.cos(B)
    pts = np.stack([cx + rr * np.cos(A), y + tube * np.sin(B), z + rr * np.sin(A)], -1)
    return _grid_mesh(name, pts, material)


def build_hall(resolution):
    """A 24 x 12 m hall, 6 m to the springing of its barrel vault (radius 6 m): two rows of
    ten fluted columns carrying arches, windows in its south wall (y = -6) that a sun 35
    degrees up shines through, a camera at the west end looking east along the nave."""
    scenes.clear_scene(resolution)
    stone = scenes.diffuse("Stone", (0.7, 0.66, 0.6))
    floor = scenes.diffuse("Floor", (0.45, 0.38, 0.3))
    plaster = scenes.diffuse("Plaster", (0.8, 0.8, 0.78))
    L, W, H, R = 12.0, 6.0, 6.0, 6.0
    _plane("Floor", (-L, -W, 0.0), (2 * L, 0, 0), (0, 2 * W, 0), 120, 60, floor)
    # South wall with eight windows (1.2 m wide, from 1.5 to 4.5 m up); north wall plain.
    def windows(s, t):
        x = -L + s * 2 * L
        z = t * H
        in_x = (np.abs(((x + L) % 3.0) - 1.5) < 0.6)
        return ~(in_x & (z > 1.5) & (z < 4.5))
    _plane("WallSouth", (-L, -W, 0.0), (2 * L, 0, 0), (0, 0, H), 240, 60, plaster, windows)
    _plane("WallNorth", (L, W, 0.0), (-2 * L, 0, 0), (0, 0, H), 120, 30, plaster)
    _plane("WallWest", (-L, W, 0.0), (0, -2 * W, 0), (0, 0, H + R), 60, 60, plaster)
    _plane("WallEast", (L, -W, 0.0), (0, 2 * W, 0), (0, 0, H + R), 60, 60, plaster)
    # The barrel vault over the nave: a half cylinder along x.
    a = np.linspace(0.0, math.pi, 97)
    x = np.linspace(-L, L, 241)
    X, A = np.meshgrid(x, a, indexing="ij")
    vault = np.stack([X, R * np.cos(A), H + R * np.sin(A)], -1)
    _grid_mesh("Vault", vault, plaster)
    count = 0
    for row, y in enumerate((-3.5, 3.5)):
        xs = np.linspace(-10.8, 10.8, 10)
        for i, cx in enumerate(xs):
            _column(f"Column{row}{i}", cx, y, 0.35, 4.5, 48, 66, stone)
            count += 1
        for i in range(9):
            _arch(f"Arch{row}{i}", xs[i], xs[i + 1], y, 4.5, 0.25, 64, 16, stone)
    scenes.light("SUN", (-5.0, -20.0, 14.0), target=(0.0, 0.0, 0.0), energy=4.0)
    scenes.camera((-11.0, -1.0, 2.2), (4.0, 1.0, 3.5), angle_deg=70.0)
    tris = sum(len(o.data.polygons) for o in bpy.data.objects if o.type == "MESH")
    return {"triangles": tris, "columns": count}
