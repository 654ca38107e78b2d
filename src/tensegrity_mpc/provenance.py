"""What produced an artefact: package version, git commit, robot parameters."""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

from tensegrity_mpc import __version__
from tensegrity_mpc.robot import RobotParameters


def git_commit() -> str:
    """The checkout's commit (``+dirty`` if modified), or ``unknown`` outside a checkout."""
    folder = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True, timeout=5
        )
        if commit.returncode != 0:
            return "unknown"
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    dirty = "+dirty" if status.returncode == 0 and status.stdout.strip() else ""
    return commit.stdout.strip() + dirty


def robot_parameters_dict(params: RobotParameters) -> dict[str, float]:
    return {f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)}


def provenance(params: RobotParameters) -> dict:
    return {
        "package_version": __version__,
        "git_commit": git_commit(),
        "robot_parameters": robot_parameters_dict(params),
    }


def software_versions() -> dict[str, str]:
    """Versions of Python and the libraries results depend on, and the machine's CPU count."""
    import importlib.metadata
    import os
    import platform

    versions = {"python": platform.python_version(), "platform": platform.platform()}
    for package in ("tensegrity-mpc", "mujoco", "torch", "numpy", "ray"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    versions["cpu_count"] = str(os.cpu_count())
    return versions
