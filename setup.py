"""ament_python package setup for vib_twin (works with colcon and with pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vib_twin"

# One entry per executable; `ros2 run vib_twin <name>` finds them in lib/vib_twin.
NODES = {
    "cab_seat_sim": "vib_twin.nodes.cab_seat_sim:main",
    "bag_recorder": "vib_twin.nodes.bag_recorder:main",
    "isolation_table_sim": "vib_twin.nodes.isolation_table_sim:main",
    "stage_trajectory": "vib_twin.nodes.stage_trajectory:main",
    "joint_rig_sim": "vib_twin.nodes.joint_rig_sim:main",
    "yaw_controller": "vib_twin.nodes.yaw_controller:main",
    "bag_player": "vib_twin.nodes.bag_player:main",
    "vibration_monitor": "vib_twin.nodes.vibration_monitor:main",
    "modal_tracker": "vib_twin.nodes.modal_tracker:main",
}

# Every third-party package vib_twin imports at run time (its benchmark and function-level
# imports included), so `pip install .` alone gives a working vib-twin and every node.
# requirements.txt pins the versions tested. Lower bounds: numpy 2 (np.trapezoid) and the first
# releases of the numerics packages built for it; Jazzy's series of the ROS wheels; rosbags'
# tested minor series (its 0.x API changes between minors); mcap's and backports.zstd's 1.x API.
RUNTIME_REQUIREMENTS = [
    "ros-jazzy-rclpy[fastrtps]>=7.1",
    "ros-jazzy-common-interfaces>=5.3",
    "rosbags>=0.11",
    "mcap>=1.0",
    'backports.zstd>=1.0; python_version < "3.14"',
    "numpy>=2.0",
    "scipy>=1.13",
    "PyYAML>=6.0",
    "matplotlib>=3.9",
    "pyarrow>=16",
    "numba>=0.60",
    "dask>=2024.8",
    "distributed>=2024.8",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.sh")),
        *(
            (f"share/{PACKAGE}/{folder}", glob(f"{folder}/*.yaml"))
            for folder in sorted(glob("msg_examples/*"))
        ),
    ],
    python_requires=">=3.11",
    install_requires=RUNTIME_REQUIREMENTS,
    zip_safe=True,
    maintainer="vib_twin developers",
    maintainer_email="vib_twin@example.com",
    description="Digital-twin nodes for vibration engineering",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            *(f"{name} = {target}" for name, target in NODES.items()),
            "vib-twin = vib_twin.cli:main",
        ],
    },
)
