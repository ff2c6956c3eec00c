"""Speed of the scene language and the geometry core (prints figures; not a test).

    .venv/bin/python benchmarks/bench_language_geometry.py
"""

from __future__ import annotations

import time

from model_runtime import geometry, language
from model_runtime.language import Door, Wall


def grid_scene(rooms: int) -> language.Scene:
    """`rooms` 5 m × 4 m rooms in rows of 25, neighbours 0.16 m apart, a door through each shared wall."""
    walls, doors = [], []
    for k in range(rooms):
        x0, y0 = (k % 25) * 5.16, (k // 25) * 4.16
        corners = [(x0, y0), (x0 + 5, y0), (x0 + 5, y0 + 4), (x0, y0 + 4)]
        first = len(walls)
        for i, p in enumerate(corners):
            q = corners[(i + 1) % 4]
            walls.append(Wall(id=len(walls), a=(p[0], p[1], 0.0), b=(q[0], q[1], 0.0), height=2.5))
        if k % 25:  # a door to the room on the left: its east wall is first - 3, our west wall first + 3
            doors.append(Door(id=1000 + len(doors), wall0_id=first + 3, wall1_id=first - 3,
                              position=(x0 - 0.08, y0 + 2.0, 1.0), width=0.9, height=2.0))
    return language.Scene(walls=walls, doors=doors)


def timed(label: str, fn, repeat: int = 3):
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    print(f"{label:<44} {best * 1000:9.1f} ms")
    return result


def main() -> None:
    for rooms in (12, 250):
        scene = grid_scene(rooms)
        text = language.format(scene)
        print(f"-- {len(scene.walls)} walls, {len(scene.doors)} doors, {text.count(chr(10))} lines")
        timed("parse (with validation)", lambda: language.parse(text))
        timed("format", lambda: language.format(scene))
        timed("find_rooms", lambda: geometry.find_rooms(scene.walls))
        timed("wall_extents (thickness 0.2)", lambda: geometry.wall_extents(scene.walls, 0.2))
        timed("attach_openings", lambda: geometry.attach_openings(scene))
    lines = "".join(f"make_wall, id={i}, a_x={i * 0.5}, a_y=0.0, a_z=0.0, b_x={i * 0.5 + 0.25}, b_y=1e-05, "
                    f"b_z=0.0, height=2.5, thickness=0.0\n" for i in range(100_000))
    print("-- 100,000 wall lines")
    big = timed("parse", lambda: language.parse(lines), repeat=1)
    timed("format", lambda: language.format(big), repeat=1)


if __name__ == "__main__":
    main()
