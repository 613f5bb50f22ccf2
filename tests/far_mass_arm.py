"""The shipped serial arm with link_4's centre of mass 1000 km away: a model on which the
dynamic plant's solver (SAP) fails to converge within a few steps."""

from pathlib import Path

from vf_drake.model_paths import MODELS_DIR


def WriteFarMassArm(folder) -> Path:
    """Writes the arm's SDFormat file into ``folder``; returns its path."""
    arm = (MODELS_DIR / "serial_arm/serial_arm.sdf").read_text()
    inertial = "<inertial>\n        <pose>0 0 0.0443 0 0 0</pose>"
    assert arm.count(inertial) == 1
    path = Path(folder) / "far_mass.sdf"
    path.write_text(arm.replace(inertial, inertial.replace("0 0 0.0", "-1e6 0 0.0")))
    return path
