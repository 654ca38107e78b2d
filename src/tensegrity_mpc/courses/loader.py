"""Load courses by bundled name or from a TOML file, with one-line errors."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from tensegrity_mpc.courses.schema import Course
from tensegrity_mpc.courses.variants import RANDOMIZED_BASES, VARIANT_SUFFIX, randomize_course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.validation import describe_validation_error, parse_toml_model, require_file

__all__ = ["describe_validation_error", "known_course_names", "load_course", "parse_course"]

_DATA_PACKAGE = "tensegrity_mpc.courses.data"


def bundled_course_names() -> list[str]:
    """Names of the courses shipped with the package, sorted."""
    folder = resources.files(_DATA_PACKAGE)
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def parse_course(text: str, source: str) -> Course:
    """Parse and validate course TOML text; ``source`` names it in error messages."""
    return parse_toml_model(Course, text, f"course file {source}")


def known_course_names() -> list[str]:
    """Bundled course names and the names of their randomised variants."""
    return bundled_course_names() + [f"{base}{VARIANT_SUFFIX}" for base in RANDOMIZED_BASES]


def load_course(name_or_path: str | Path, variant_seed: int = 0) -> Course:
    """A bundled course by name (e.g. ``"flat"``), or a course TOML file by path.

    ``NAME_random`` (for the courses in ``RANDOMIZED_BASES``) gives the randomised variant
    of ``NAME`` drawn with ``variant_seed``.
    """
    text_name = str(name_or_path)
    names = bundled_course_names()
    base = text_name.removesuffix(VARIANT_SUFFIX)
    if text_name.endswith(VARIANT_SUFFIX) and base in RANDOMIZED_BASES:
        return randomize_course(load_course(base), variant_seed)
    if text_name in names:
        data = resources.files(_DATA_PACKAGE).joinpath(f"{text_name}.toml").read_text()
        return parse_course(data, f"<bundled {text_name}>")
    path = Path(text_name)
    looks_like_path = path.suffix == ".toml" or "/" in text_name or path.exists()
    if not looks_like_path:
        raise UserError(
            f"unknown course {text_name!r}; known courses: {', '.join(known_course_names())}"
        )
    require_file(path, f"course file {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise UserError(f"course file {path}: cannot read: {error}") from None
    course = parse_course(text, str(path))
    if course.terrain is not None and course.terrain.image is not None:
        # The image is found beside the course file, wherever the command runs.
        terrain = course.terrain.with_image_at(path.resolve().parent)
        course = course.model_copy(update={"terrain": terrain})
    return course
