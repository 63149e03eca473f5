"""ament_python package: the ROS 2 nodes of lstm-planner."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "lstm_planner_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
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
            "dataset_client = lstm_planner_ros.dataset_client:main",
            "demo = lstm_planner_ros.demo:main",
        ],
    },
)
