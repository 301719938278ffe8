"""The CMU skeleton hierarchy: each bone's parent in CMU's ASF files.

Data knowledge, read once from the ``:hierarchy`` section of ``35.asf`` and kept
here so that models (e.g. the per-joint GP-NARX of
:mod:`rgp_zoo.models.narx_skeleton`) can couple joints to their parents without
reading a skeleton file.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["CMU_HIERARCHY"]

#: ``child -> parent`` of the CMU ASF skeletons (the ``:hierarchy`` of ``35.asf``,
#: identical in subjects 64 and 118), including the bones without dofs
#: (``lhipjoint``, ``rhipjoint``) that joints are parented *through*.
CMU_HIERARCHY: Mapping[str, str] = MappingProxyType(
    {
        "lhipjoint": "root",
        "rhipjoint": "root",
        "lowerback": "root",
        "lfemur": "lhipjoint",
        "ltibia": "lfemur",
        "lfoot": "ltibia",
        "ltoes": "lfoot",
        "rfemur": "rhipjoint",
        "rtibia": "rfemur",
        "rfoot": "rtibia",
        "rtoes": "rfoot",
        "upperback": "lowerback",
        "thorax": "upperback",
        "lowerneck": "thorax",
        "lclavicle": "thorax",
        "rclavicle": "thorax",
        "upperneck": "lowerneck",
        "head": "upperneck",
        "lhumerus": "lclavicle",
        "lradius": "lhumerus",
        "lwrist": "lradius",
        "lhand": "lwrist",
        "lthumb": "lwrist",
        "lfingers": "lhand",
        "rhumerus": "rclavicle",
        "rradius": "rhumerus",
        "rwrist": "rradius",
        "rhand": "rwrist",
        "rthumb": "rwrist",
        "rfingers": "rhand",
    }
)
