"""Where the project's models live, and a Drake parser that resolves ``package://vf_drake/...``."""

from pathlib import Path

from pydrake.multibody.parsing import Parser

#: The ``models/`` folder at the top of the repository; holds ``package.xml``.
MODELS_DIR = Path(__file__).resolve().parents[1] / "models"

#: The ROS package name under which ``models/`` resolves.
PACKAGE_NAME = "vf_drake"


def MakeParser(plant, scene_graph=None) -> Parser:
    """Returns a Drake ``Parser`` for ``plant`` that resolves ``package://vf_drake/...``.

    ``scene_graph`` may be given when the plant is not yet registered with one.
    """
    parser = Parser(plant, scene_graph) if scene_graph is not None else Parser(plant)
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser
