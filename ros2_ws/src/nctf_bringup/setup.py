"""ament_python package of the graph bring-up, the CLI, the recorder, replay, bag core,
sweeps and the paper reproduction; colcon builds it."""

from glob import glob

from setuptools import find_packages, setup

package_name = "nctf_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + package_name + "/config/foxglove", glob("config/foxglove/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="NCTF stage maintainers",
    maintainer_email="maintainers@nctf-stage.dev",
    description="MCAP recorder, bag replay and bag analysis core for the NCTF stage graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = nctf_bringup.recorder_node:main",
            "replay_node = nctf_bringup.replay_node:main",
            "stage_container = nctf_bringup.stage_container:main",
            "foxglove_view = nctf_bringup.foxglove_view_node:main",
            "graph = nctf_bringup.graph.cli:main",
            "nctf = nctf_bringup.cli:main",
            "reproduce_paper = nctf_bringup.reproduction:main",
            "sweep = nctf_bringup.sweeps.cli:main",
            "bag_figures = nctf_bringup.bag_figures:main",
        ],
    },
)
