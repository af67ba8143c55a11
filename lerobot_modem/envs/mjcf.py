"""Compose task models: the Panda arm + an end effector, served to the task scenes as robot.xml.

The arm (assets/panda_arm.xml) is written once; each end effector (assets/ee_<name>.xml) is a small
MJCF whose worldbody children are grafted onto the arm's link7 and whose other sections (defaults,
contacts, actuators, ...) are appended. Task scenes `<include file="robot.xml"/>`, resolved from
memory, so the arm's gains and limits cannot diverge between tasks.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco

ASSETS_DIR = Path(__file__).parent / "assets"
END_EFFECTORS = ("gripper", "dmanus")


def robot_xml(end_effector: str = "gripper") -> str:
    """MJCF text of the arm with `end_effector` mounted on link7."""
    if end_effector not in END_EFFECTORS:
        raise ValueError(f"end_effector must be one of {END_EFFECTORS}, got {end_effector!r}")
    arm = ET.parse(ASSETS_DIR / "panda_arm.xml").getroot()
    ee = ET.parse(ASSETS_DIR / f"ee_{end_effector}.xml").getroot()
    link7 = arm.find(".//body[@name='link7']")
    assert link7 is not None, "panda_arm.xml must define body link7"
    for section in ee:
        if section.tag == "worldbody":
            link7.extend(list(section))
        else:
            arm.append(section)  # MJCF accepts repeated top-level sections
    return ET.tostring(arm, encoding="unicode")


def load_model(scene_file: str, end_effector: str = "gripper") -> mujoco.MjModel:
    """Compile a task scene (assets/<scene_file>) with the given end effector."""
    assets = {
        "robot.xml": robot_xml(end_effector).encode(),
        "scene_common.xml": (ASSETS_DIR / "scene_common.xml").read_bytes(),
    }
    return mujoco.MjModel.from_xml_string((ASSETS_DIR / scene_file).read_text(), assets=assets)
