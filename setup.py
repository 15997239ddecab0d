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
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*", "bench", "bench.*"]),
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
    install_requires=["setuptools"],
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
