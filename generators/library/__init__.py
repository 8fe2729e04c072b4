"""The built-in procedural object library: the paper's nine categories, written to disk in the
PartNet-Mobility layout (and the Shape2Motion layout where Shape2Motion has the category) so that
built-in objects go through the same loaders as real data. See README.md in this folder."""

from generators.library.build import (
    CATEGORIES,
    LAYOUTS,
    PM_CATEGORY,
    S2M_CATEGORY,
    build_library,
    make_object,
    object_id,
)
from generators.library.spec import GENERATOR_VERSION, ObjectSpec, PartSpec, to_articulated

__all__ = [
    "CATEGORIES",
    "GENERATOR_VERSION",
    "LAYOUTS",
    "PM_CATEGORY",
    "S2M_CATEGORY",
    "ObjectSpec",
    "PartSpec",
    "build_library",
    "make_object",
    "object_id",
    "to_articulated",
]
