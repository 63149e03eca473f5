"""ament_python package: the ROS-free core of lstm-planner."""

from setuptools import find_packages, setup

PACKAGE = "lstm_planner_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The C source of the native recall kernel, compiled on first use (native_recall.py).
    package_data={PACKAGE: ["native/*.c"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="lstm-planner maintainers",
    maintainer_email="maintainers@lstm-planner.dev",
    description="ROS-free core of lstm-planner: maps, OMPL expert, CAE + LSTM, planner.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "lstm-planner = lstm_planner_core.cli:main",
        ],
    },
)
