"""ament_python package of the NCTF controller and tuner; colcon builds it."""

from glob import glob

from setuptools import find_packages, setup

package_name = "nctf_controller"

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
    description="NCTF controller and tuner for a ballscrew stage (Maeda & Sato 2008)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller_node = nctf_controller.controller_node:main",
            "tuner_node = nctf_controller.tuner_node:main",
        ],
    },
)
