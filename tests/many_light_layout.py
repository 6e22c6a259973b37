"""Where the many-lights scenes put their lights: n points of a Halton sequence (bases 2, 3, 5)
in the upper part of the Cornell room, above both boxes and away from the walls. Plain Python,
shared by the core's scenes (core_scenes.py) and Blender's (blender/many_light_scenes.py), so
that both render the same lights."""

# The box the lights fill: x, y, z ranges in the Cornell room (m).
LIGHT_BOX = ((-0.85, 0.85), (-0.6, 0.85), (1.3, 1.9))


def _radical_inverse(i, base):
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def light_positions(n, box=LIGHT_BOX):
    """n positions (x, y, z), the i-th from the Halton point i + 1."""
    return [tuple(lo + (hi - lo) * _radical_inverse(i + 1, b)
                  for (lo, hi), b in zip(box, (2, 3, 5))) for i in range(n)]
