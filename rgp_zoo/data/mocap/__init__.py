"""Motion capture: ASF/AMC read and write, skeleton kinematics, CMU data.

Import what you need from here; nothing is read at import time.
"""

from rgp_zoo.data.mocap.amc import (
    CMU_FRAME_RATE,
    Motion,
    format_amc,
    parse_amc,
    read_amc,
    sample_every,
    write_amc,
)
from rgp_zoo.data.mocap.asf import parse_asf, read_asf
from rgp_zoo.data.mocap.asf_writer import format_asf, write_asf
from rgp_zoo.data.mocap.channels import (
    CMU_AMC_BONE_ORDER,
    CMU_SKELETON_BONE_ORDER,
    ROOT_CHANNELS,
    amc_to_skeleton_order,
    channel_permutation,
    skeleton_bone_order,
    skeleton_to_amc_order,
)
from rgp_zoo.data.mocap.download import download_cmu
from rgp_zoo.data.mocap.errors import ChecksumError, DownloadError, MocapFormatError
from rgp_zoo.data.mocap.kinematics import (
    bone_lengths,
    euler_matrices,
    forward_kinematics,
)
from rgp_zoo.data.mocap.skeleton import Bone, Root, Skeleton

__all__ = [
    "Bone",
    "CMU_AMC_BONE_ORDER",
    "CMU_FRAME_RATE",
    "CMU_SKELETON_BONE_ORDER",
    "ChecksumError",
    "DownloadError",
    "MocapFormatError",
    "Motion",
    "ROOT_CHANNELS",
    "Root",
    "Skeleton",
    "amc_to_skeleton_order",
    "bone_lengths",
    "channel_permutation",
    "download_cmu",
    "euler_matrices",
    "format_amc",
    "format_asf",
    "forward_kinematics",
    "parse_amc",
    "parse_asf",
    "read_amc",
    "read_asf",
    "sample_every",
    "skeleton_bone_order",
    "skeleton_to_amc_order",
    "write_amc",
    "write_asf",
]
