"""Where the MJCF files live, in an installed wheel and in a source checkout."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

ROBOT_XML = "khepera_iv.xml"
SCENE_XML = "scene.xml"


def models_dir() -> Path:
    """Returns the directory that holds `khepera_iv.xml` and `scene.xml`.

    An installed wheel carries the top-level `models/` folder as `khepera_mj/models` (hatch
    force-include); that copy is used when present. Running from a source checkout, where the
    package directory has no `models/`, falls back to the checkout's top-level `models/`.

    Raises:
        FileNotFoundError: If neither location holds the robot file.
    """
    packaged = importlib.resources.files("khepera_mj") / "models"
    if packaged.is_dir() and (packaged / ROBOT_XML).is_file():
        # A wheel install is a plain directory on disk, so the Traversable is a real path.
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parents[1] / "models"
    if (checkout / ROBOT_XML).is_file():
        return checkout
    raise FileNotFoundError(
        f"no {ROBOT_XML} in the installed package ({packaged}) nor in the checkout ({checkout})"
    )


def robot_xml_path() -> Path:
    """Returns the path of the robot-only MJCF file, `khepera_iv.xml`."""
    return models_dir() / ROBOT_XML


def scene_xml_path() -> Path:
    """Returns the path of the stand-alone scene, `scene.xml` (floor, lights, the robot)."""
    return models_dir() / SCENE_XML
