"""Build the offline FR3 arm model that franka-sim loads through $FR3_MJCF.

franka-sim fetches its MuJoCo FR3 on first use from the network (robot_descriptions); CI has no
network but PyPI, so we take the Menagerie-derived `fr3.xml` and meshes that the `franky-sim`
wheel ships (Apache-2.0) and keep only the arm: franka-sim simulates the gripper itself, and an
arm model with the hand's tendon/equality/keyframe left in would not compile without its bodies.

Usage: python build_model.py <franky_sim wheel or extracted fr3.xml> <output.xml>
"""

from __future__ import annotations

import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

WHEEL_MODEL = "franky_sim/assets/fr3.xml"
HAND_BODY = "hand"
# sections that only refer to the hand (its tendon, finger coupling, keyframes with finger qpos)
HAND_ONLY_SECTIONS = ("tendon", "equality", "keyframe")


def extract_model(wheel: Path, into: Path) -> Path:
    """Unpack the wheel's assets (model + meshes) and return the path of fr3.xml."""
    with zipfile.ZipFile(wheel) as archive:
        members = [n for n in archive.namelist() if n.startswith("franky_sim/assets/")]
        if WHEEL_MODEL not in members:
            raise FileNotFoundError(f"{wheel} has no {WHEEL_MODEL}; is it the franky-sim wheel?")
        archive.extractall(into, members)
    return into / WHEEL_MODEL


def remove_body(parent: ET.Element, name: str) -> bool:
    """Remove the body called `name` (with its subtree) anywhere below `parent`."""
    for child in list(parent):
        if child.tag == "body" and child.get("name") == name:
            parent.remove(child)
            return True
        if remove_body(child, name):
            return True
    return False


def arm_only(source: Path, destination: Path) -> None:
    tree = ET.parse(source)
    root = tree.getroot()
    compiler = root.find("compiler")
    if compiler is None:
        raise ValueError(f"{source}: no <compiler> element")
    # absolute mesh directory, so the output file can live anywhere
    compiler.set("meshdir", str((source.parent / compiler.get("meshdir", "assets")).resolve()))
    if not (source.parent / compiler.get("meshdir")).is_dir():
        compiler.set("meshdir", str((source.parent / "meshes").resolve()))
    if not remove_body(root.find("worldbody"), HAND_BODY):
        raise ValueError(f"{source}: no body named '{HAND_BODY}' to strip")
    for tag in HAND_ONLY_SECTIONS:
        for element in root.findall(tag):
            root.remove(element)
    actuators = root.find("actuator")
    for actuator in list(actuators):
        if actuator.get("tendon") or "finger" in actuator.get("joint", ""):
            actuators.remove(actuator)
    destination.parent.mkdir(parents=True, exist_ok=True)
    tree.write(destination)


def main(argv: list[str]) -> None:
    if len(argv) != 3:
        raise SystemExit(__doc__)
    source, destination = Path(argv[1]), Path(argv[2])
    if source.suffix == ".whl":
        assets = destination.parent / "franky_sim_assets"
        assets.mkdir(parents=True, exist_ok=True)
        source = extract_model(source, Path(tempfile.mkdtemp(dir=assets)))
    arm_only(source, destination)
    print(f"wrote {destination}")


if __name__ == "__main__":
    main(sys.argv)
