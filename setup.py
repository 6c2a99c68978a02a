"""ament_python package definition of amscr_ros (also installs as a plain pip package)."""

from __future__ import annotations

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "amscr_ros"
NODES = ("coil_driver", "rig_sim", "tracker", "predictor", "recorder", "sweep")


def _data_files() -> list[tuple[str, list[str]]]:
    """Files a ROS install needs under share/amscr_ros (configs, launch, msg defs)."""
    files = [
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
    ]
    for folder in sorted({p.parent for p in Path("config").rglob("*.yaml")}):
        files.append((f"share/{PACKAGE}/{folder}", sorted(str(p) for p in folder.glob("*.yaml"))))
    return files


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=_data_files(),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="amscr_ros maintainers",
    maintainer_email="maintainers@amscr-ros.org",
    description="Energy-model engine and ROS 2 nodes for magnetic soft continuum robots",
    license="Apache-2.0",
    python_requires=">=3.10",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [f"amscr = {PACKAGE}.cli:main"]
        + [f"{node} = {PACKAGE}.nodes.{node}:main" for node in NODES],
    },
)
