"""Navigation courses: the TOML format, the loader and the bundled courses."""

from tensegrity_mpc.courses.loader import (
    bundled_course_names,
    known_course_names,
    load_course,
    parse_course,
)
from tensegrity_mpc.courses.schema import Box, Course, Goal, Start
from tensegrity_mpc.courses.variants import (
    RANDOMIZED_BASES,
    hill_course,
    randomize_course,
    step_course,
)

__all__ = [
    "RANDOMIZED_BASES",
    "Box",
    "Course",
    "Goal",
    "Start",
    "bundled_course_names",
    "hill_course",
    "known_course_names",
    "load_course",
    "parse_course",
    "randomize_course",
    "step_course",
]
