"""ament_python package: the ROS 2 nodes of lstm-planner."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "lstm_planner_ros"
HERE = os.path.dirname(os.path.abspath(__file__))
# The repository's shipped models (models/<name>/...), installed to share/<pkg>/models/<name>/
# so the planner node's default model_path works from any install. The directory may not
# exist (a checkout without trained models): then nothing is installed.
MODELS_DIR = os.path.normpath(os.path.join(HERE, "..", "..", "models"))


def model_data_files(models_dir: str = MODELS_DIR) -> list[tuple[str, list[str]]]:
    """data_files entries for every file under ``models_dir`` (hidden files skipped)."""
    if not os.path.isdir(models_dir):
        return []
    entries = []
    for root, dirs, files in os.walk(models_dir):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        keep = sorted(f for f in files if not f.startswith("."))
        if not keep:
            continue
        rel = os.path.relpath(root, models_dir)
        target = os.path.join("share", PACKAGE, "models", rel) if rel != "." else \
            os.path.join("share", PACKAGE, "models")
        # setuptools wants source paths relative to the directory setup.py runs in.
        entries.append((os.path.normpath(target),
                        [os.path.relpath(os.path.join(root, f)) for f in keep]))
    return entries


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        *model_data_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lstm-planner maintainers",
    maintainer_email="maintainers@lstm-planner.dev",
    description="ROS 2 nodes of lstm-planner: planner node and dataset-builder node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner_node = lstm_planner_ros.planner_node:main",
            "dataset_builder_node = lstm_planner_ros.dataset_builder_node:main",
            "map_publisher = lstm_planner_ros.map_publisher:main",
            "send_goal = lstm_planner_ros.send_goal:main",
            "plan_client = lstm_planner_ros.plan_client:main",
            "demo = lstm_planner_ros.demo:main",
        ],
    },
)
