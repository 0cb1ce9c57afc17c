"""ament_python package unicycle_control (also installable with pip)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "unicycle_control"

# Console scripts: the nodes (the names `ros2 run` uses) and the tools.
NODES = ("reference_trajectory", "kinematic_controller", "dynamic_compensator", "robot_sim", "view_publisher",
         "foxglove_server", "bag_recorder", "bag_player")
TOOLS = {
    "unicycle-sim": "unicycle_control.tools.simulate:main",
    "unicycle-run": "unicycle_control.tools.run_graph:main",
    "unicycle-analyze": "unicycle_control.tools.analyze:main",
    "unicycle-bag": "unicycle_control.tools.bag:main",
    "unicycle-sweep": "unicycle_control.tools.sweep:main",
    "unicycle-tune": "unicycle_control.tools.tune:main",
    "unicycle-identify": "unicycle_control.tools.identify:main",
    "unicycle-view": "unicycle_control.tools.view:main",
    "unicycle-compare": "unicycle_control.tools.compare:main",
}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: ["fastdds_local.xml", "fastdds_announcements.xml"]},  # Fast DDS profiles (tools/run_graph.py)
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + package_name + "/config/paths", sorted(glob("config/paths/*"))),
        ("share/" + package_name + "/config/foxglove", sorted(glob("config/foxglove/*.json"))),
        ("share/" + package_name + "/config/rviz", sorted(glob("config/rviz/*.rviz"))),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    python_requires=">=3.10",
    # Ranges that install together from PyPI on Python 3.11; the scripts' venv
    # installs the exact versions of requirements/lock.txt (scripts/lock).
    # Required: what the nodes and the offline simulation import.
    install_requires=[
        "numpy>=1.24,<3",
        "scipy>=1.10,<2",
        "toppra>=0.6,<0.7",  # time parameterisation of paths (core/path.py)
        "PyYAML>=6",
        "mcap>=1.1,<2",
        "rosbags>=0.10,<0.12",
    ],
    # The rest is imported only where it is used (unicycle_control/extras.py:
    # a command that needs a missing extra names it and exits 2).
    extras_require={
        # The ROS 2 Jazzy runtime from PyPI wheels (a ROS install provides it instead).
        "ros": ["ros-jazzy-rclpy[fastrtps]>=7.1,<7.2", "ros-jazzy-common-interfaces>=5.3,<5.4",
                "ros-jazzy-domain-coordinator>=0.12,<0.13",
                "ros-jazzy-visualization-msgs>=5.3,<5.4"],  # the view's markers (nodes/view_publisher.py)
        # The physics plant (core/physics.py, --plant physics, robot_sim model: physics):
        # rigid bodies, wheel contact, servo loops.
        "physics": ["mujoco>=3.1,<5"],
        # The figures: unicycle-sim --out, unicycle-analyze --plots, unicycle-identify --plots.
        "analysis": ["matplotlib>=3.7,<4"],
        # unicycle-sweep / unicycle-tune / the saturation study: search, distribution, its figures.
        "tune": ["optuna>=4,<6", "cmaes>=0.10", "dask>=2024.1", "distributed>=2024.1", "matplotlib>=3.7,<4"],
        # The live view: unicycle-view, unicycle-run --foxglove (nodes/foxglove_server.py).
        "view": ["foxglove-sdk>=0.30,<0.31"],
        # pytest-xdist: scripts/run-tests runs the suite in two processes.
        "test": ["pytest>=8", "pytest-xdist>=3.8", "websockets>=12", "hypothesis>=6", "mcap-ros2-support>=0.5,<1",
                 "colcon-common-extensions>=0.3", "setuptools<80"],
    },
    zip_safe=True,
    maintainer="unicycle_control maintainers",
    maintainer_email="maintainers@unicycle-control.invalid",
    description="Trajectory tracking of unicycle-like robots with adaptive dynamic compensation (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{n} = unicycle_control.nodes.{n}:main" for n in NODES]
        + [f"{k} = {v}" for k, v in TOOLS.items()],
    },
)
