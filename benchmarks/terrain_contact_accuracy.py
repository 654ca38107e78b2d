"""Accuracy of the differentiable terrain contact (``model.terrain_contact``).

Run: ``.venv/bin/python benchmarks/terrain_contact_accuracy.py [--course rough] [--count 50]``.
On the course's heightfield, at random places, prints the largest and median error of:

- point distances against brute force (the nearest of 241 x 241 surface samples within
  12 cm), for points 0-8 cm above the terrain;
- sphere penetration depth and contact normal against MuJoCo's own contact with the same
  hfield (spheres of 2 cm radius pressed 1-8 mm in);
- capsule distances (a 0.33 m rod 2-6 cm above the terrain, tilted by up to 17 degrees)
  against the lowest of 2,001 points along its axis.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.terrain_contact import (
    TerrainTensors,
    capsule_terrain,
    point_terrain,
    sphere_terrain,
)
from tensegrity_mpc.sim.contacts import sphere_terrain_contact


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--course", default="rough")
    parser.add_argument("--count", type=int, default=50, help="random places per check")
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    course = load_course(arguments.course)
    field = course.heightfield()
    if field is None:
        raise SystemExit(f"course {course.name} has no terrain")
    terrain = TerrainTensors.from_heightfield(field, dtype=torch.float64)
    rng = np.random.default_rng(arguments.seed)
    xmin, xmax, ymin, ymax = course.bounds

    def place() -> tuple[float, float]:
        return rng.uniform(xmin + 0.3, xmax - 0.3), rng.uniform(ymin + 0.3, ymax - 0.3)

    point_errors = []
    for _ in range(arguments.count):
        x, y = place()
        z = float(field.height_at(x, y)) + rng.uniform(0.0, 0.08)
        ours = float(point_terrain(torch.tensor([x, y, z], dtype=torch.float64), terrain).distance)
        point_errors.append(abs(ours - field.dense_distance(np.array([x, y, z]))))

    radius = 0.02
    depth_errors, normal_errors = [], []
    for _ in range(arguments.count):
        x, y = place()
        z = float(field.height_at(x, y)) + radius - rng.uniform(0.001, 0.008)
        found = sphere_terrain_contact(course, np.array([x, y, z]), radius)
        if found is None:
            continue
        mujoco_distance, normal = found
        ours = sphere_terrain(
            torch.tensor([x, y, z], dtype=torch.float64),
            torch.tensor(radius, dtype=torch.float64),
            terrain,
        )
        depth_errors.append(abs(float(ours.distance) - mujoco_distance))
        normal_errors.append(np.degrees(np.arccos(np.clip(normal @ ours.normal.numpy(), -1, 1))))

    capsule_errors = []
    for _ in range(arguments.count):
        x, y = place()
        turn = rng.uniform(0, np.pi)
        a0 = np.array([x, y, float(field.height_at(x, y)) + rng.uniform(0.02, 0.06)])
        a1 = a0 + 0.33 * np.array([np.cos(turn), np.sin(turn), rng.uniform(-0.3, 0.3)])
        ours = capsule_terrain(
            torch.tensor(a0), torch.tensor(a1), torch.tensor(0.01, dtype=torch.float64), terrain
        )
        along = a0 + np.linspace(0.0, 1.0, 2001)[:, None] * (a1 - a0)
        dense = point_terrain(torch.tensor(along), terrain).distance.numpy().min() - 0.01
        capsule_errors.append(abs(float(ours.distance) - dense))

    print(f"course {course.name}, {arguments.count} places per check, seed {arguments.seed}")
    print("| check | largest error | median error |")
    print("|---|---|---|")
    for label, values, unit, scale in (
        ("point distance vs brute force", point_errors, "mm", 1000),
        ("sphere depth vs MuJoCo", depth_errors, "mm", 1000),
        ("sphere normal vs MuJoCo", normal_errors, "deg", 1),
        ("capsule distance vs 2,001 axis points", capsule_errors, "mm", 1000),
    ):
        values = np.asarray(values) * scale
        print(f"| {label} | {values.max():.4f} {unit} | {np.median(values):.4f} {unit} |")


if __name__ == "__main__":
    main()
