"""ament_python package of the emulated stage; colcon builds it, `ros2 run` starts it."""

from glob import glob

from setuptools import find_packages, setup

package_name = "ballscrew_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="NCTF stage maintainers",
    maintainer_email="maintainers@nctf-stage.dev",
    description="Emulated ultra-precision ballscrew servo stage (Maeda & Sato 2008)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = ballscrew_sim.sim_node:main",
        ],
    },
)
