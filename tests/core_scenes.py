"""Scenes built directly as core arrays (no Blender): boxes and planes for the core's tests."""

import numpy as np

from rsm_render import core


class SceneBuilder:
    """Accumulates quads and boxes into the core's flat scene arrays."""

    def __init__(self):
        self.positions, self.normals, self.tris, self.mats = [], [], [], []
        self.albedo, self.emission, self.lights = [], [], []

    def material(self, albedo, emission=(0.0, 0.0, 0.0)):
        self.albedo.append(albedo)
        self.emission.append(emission)
        return len(self.albedo) - 1

    def quad(self, corner, edge_u, edge_v, material, subdivide=1):
        """A flat parallelogram corner + s*edge_u + t*edge_v, split into 2*subdivide^2 triangles."""
        corner, edge_u, edge_v = (np.asarray(a, dtype=np.float64) for a in (corner, edge_u, edge_v))
        n = np.cross(edge_u, edge_v)
        n /= np.linalg.norm(n)
        k = subdivide
        s, t = np.meshgrid(np.arange(k + 1) / k, np.arange(k + 1) / k, indexing="ij")
        grid = corner + s[..., None] * edge_u + t[..., None] * edge_v
        base = sum(len(p) for p in self.positions)
        self.positions.append(grid.reshape(-1, 3))
        self.normals.append(np.tile(n, ((k + 1) ** 2, 1)))
        i = np.arange(k)[:, None] * (k + 1) + np.arange(k)[None, :]
        i = i.reshape(-1)
        a, b, c, d = i, i + (k + 1), i + (k + 2), i + 1
        self.tris.append(base + np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))
        self.mats.append(np.full(2 * k * k, material))

    def box(self, lo, hi, material, subdivide=1):
        """An axis-aligned closed box (outward normals)."""
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        q = lambda c, u, v: self.quad(c, u, v, material, subdivide)  # noqa: E731
        q((x0, y0, z0), (0, dy, 0), (dx, 0, 0))   # bottom, -z
        q((x0, y0, z1), (dx, 0, 0), (0, dy, 0))   # top, +z
        q((x0, y0, z0), (dx, 0, 0), (0, 0, dz))   # front, -y
        q((x0, y1, z0), (0, 0, dz), (dx, 0, 0))   # back, +y
        q((x0, y0, z0), (0, 0, dz), (0, dy, 0))   # left, -x
        q((x1, y0, z0), (0, dy, 0), (0, 0, dz))   # right, +x

    def light(self, type, power, **fields):
        self.lights.append(core.light_row(type, power, **fields))

    def scene(self, camera, background=(0.0, 0.0, 0.0)):
        L = len(core.LIGHT_COLUMNS)
        return {
            "positions": np.concatenate(self.positions) if self.positions else np.zeros((0, 3)),
            "normals": np.concatenate(self.normals) if self.normals else np.zeros((0, 3)),
            "triangles": np.concatenate(self.tris) if self.tris else np.zeros((0, 3)),
            "tri_material": np.concatenate(self.mats) if self.mats else np.zeros(0),
            "mat_albedo": np.array(self.albedo, dtype=np.float32).reshape(-1, 3),
            "mat_emission": np.array(self.emission, dtype=np.float32).reshape(-1, 3),
            "lights": np.array(self.lights, dtype=np.float32).reshape(-1, L),
            "camera": camera,
            "background": background,
        }


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    """Camera-to-world matrix of a camera at eye looking at target (Blender: looks down -Z)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    if abs(np.dot(z, up / np.linalg.norm(up))) > 0.999:
        up = np.array([0.0, 1.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


def perspective(eye, target, fov_deg=50.0, aspect=1.0, clip=(0.01, 100.0)):
    t = np.tan(np.radians(fov_deg) / 2)
    return {"to_world": look_at(eye, target), "ortho": False,
            "plane": (-t, t, -t / aspect, t / aspect), "clip": clip}


def orthographic(eye, target, half_width, clip=(0.0, 100.0), up=(0.0, 1.0, 0.0)):
    return {"to_world": look_at(eye, target, up), "ortho": True,
            "plane": (-half_width, half_width, -half_width, half_width), "clip": clip}


def plane_under_point(power=1000.0, height=2.0, albedo=0.8, size=20.0, light_type=None, **light):
    """A square plane of albedo `albedo` at z = 0, a light `height` above its centre pointing
    down, an orthographic camera looking straight down at the centre."""
    b = SceneBuilder()
    m = b.material((albedo,) * 3)
    b.quad((-size / 2, -size / 2, 0), (size, 0, 0), (0, size, 0), m)
    b.light(core.LIGHT_POINT if light_type is None else light_type, (power,) * 3,
            position=(0.0, 0.0, height), **light)
    return b.scene(orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10.0)))


def cornell_box(light="spot", power=300.0, boxes=True, subdivide=1, ceiling=True,
                ceiling_cells=None):
    """A closed 2 m room: white floor, ceiling and back wall, red left wall, green right wall,
    two white boxes on the floor, a camera inside near the front wall. Without the ceiling a
    sun shines in from above. ceiling_cells=(k, hole): the ceiling as k x k quads sharing their
    edges, with cell hole = (i, j) left out (hole None: closed)."""
    b = SceneBuilder()
    white = b.material((0.8, 0.8, 0.8))
    red = b.material((0.8, 0.1, 0.1))
    green = b.material((0.1, 0.8, 0.1))
    S = subdivide
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), white, S)        # floor
    if ceiling_cells is not None:
        k, hole = ceiling_cells
        for i in range(k):
            for j in range(k):
                if (i, j) != hole:
                    b.quad((-1 + 2 * i / k, -1 + 2 * j / k, 2), (0, 2 / k, 0), (2 / k, 0, 0), white)
    elif ceiling:
        b.quad((-1, -1, 2), (0, 2, 0), (2, 0, 0), white, S)    # ceiling
    b.quad((-1, 1, 0), (2, 0, 0), (0, 0, 2), white, S)         # back
    b.quad((-1, -1, 0), (0, 2, 0), (0, 0, 2), red, S)          # left, x = -1
    b.quad((1, -1, 0), (0, 0, 2), (0, 2, 0), green, S)         # right, x = +1
    b.quad((-1, -1, 0), (0, 0, 2), (2, 0, 0), white, S)        # front, y = -1 (behind camera)
    if boxes:
        b.box((-0.6, 0.0, 0.0), (-0.1, 0.5, 1.1), white)
        b.box((0.15, -0.5, 0.0), (0.65, 0.0, 0.55), white)
    if light == "spot":
        b.light(core.LIGHT_SPOT, (power,) * 3, position=(0.0, 0.0, 1.95),
                spot_size=np.radians(100.0), spot_blend=0.2, radius=0.0)
    elif light == "point":
        b.light(core.LIGHT_POINT, (power,) * 3, position=(0.0, 0.0, 1.7), radius=0.0)
    elif light == "area":
        b.light(core.LIGHT_AREA, (power,) * 3, position=(0.0, 0.0, 1.98), size_x=0.5, size_y=0.5)
    elif light == "sun":
        m = look_at((0.3, -0.2, 3.0), (0, 0, 0))
        b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=m, radius=0.0)
    return b.scene(perspective((0.0, -0.95, 1.0), (0.0, 1.0, 1.0), fov_deg=80.0))


def with_lights(sc, *rows):
    """The scene with the light rows added after its own."""
    sc = dict(sc)
    sc["lights"] = np.concatenate([sc["lights"], np.stack(rows)]).astype(np.float32)
    return sc


def with_box(sc, lo, hi, material=0):
    """The scene with a closed box (outward normals) of one of its materials added."""
    b = SceneBuilder()
    b.box(lo, hi, material)
    sc = dict(sc)
    base = len(sc["positions"])
    sc["positions"] = np.concatenate([sc["positions"], np.concatenate(b.positions)])
    sc["normals"] = np.concatenate([sc["normals"], np.concatenate(b.normals)])
    sc["triangles"] = np.concatenate([sc["triangles"], base + np.concatenate(b.tris)])
    sc["tri_material"] = np.concatenate([sc["tri_material"], np.concatenate(b.mats)])
    return sc


def many_lights_room():
    """The Cornell box with six lights, of which only the first two can change the image."""
    sc = cornell_box()  # light 0: the spot under the ceiling
    rows = [sc["lights"][0],
            # 1: a point light behind the camera, whose face toward the front wall sees nothing
            # the camera sees
            core.light_row(core.LIGHT_POINT, (50.0,) * 3, position=(0.0, -0.5, 1.0)),
            # 2: zero energy, 3: black colour
            core.light_row(core.LIGHT_POINT, (0.0,) * 3, position=(0.0, 0.0, 1.0)),
            core.light_row(core.LIGHT_SPOT, (0.0, 0.0, 0.0), position=(0.0, 0.5, 1.5)),
            # 4: a narrow spot outside the room pointing away from it
            core.light_row(core.LIGHT_SPOT, (500.0,) * 3,
                           matrix=look_at((0.0, 0.0, 2.5), (0.0, 0.0, 10.0)),
                           spot_size=np.radians(30.0)),
            # 5: a 10 uW light, 3e7 times fainter than the spot, 0.4 m above the tall box: its
            # bounce is bounded below a display step before any map is made
            core.light_row(core.LIGHT_POINT, (1e-5,) * 3, position=(-0.5, 0.5, 1.5)),
            # 6: shadows off
            core.light_row(core.LIGHT_POINT, (20.0,) * 3, position=(0.5, -0.5, 1.5),
                           use_shadow=0)]
    sc["lights"] = np.stack(rows)
    return sc


def cornell_many(n=400, total=8.0, strong=None):
    """The Cornell box lit only by n equal point lights of `total` W in all (many_light_layout's
    positions); strong=(power, position): one more point light, first in the list."""
    from many_light_layout import light_positions
    sc = cornell_box(light=None)
    rows = [] if strong is None else [core.light_row(core.LIGHT_POINT, (strong[0],) * 3,
                                                     position=strong[1], radius=0.0)]
    rows += [core.light_row(core.LIGHT_POINT, (total / n,) * 3, position=p, radius=0.0)
             for p in light_positions(n)]
    sc["lights"] = np.stack(rows).astype(np.float32)
    return sc
