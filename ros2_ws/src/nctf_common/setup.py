"""ament_python package of what the simulator and the controller share; colcon builds it."""

from setuptools import find_packages, setup

package_name = "nctf_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="NCTF stage maintainers",
    maintainer_email="maintainers@nctf-stage.dev",
    description="Hand-packed CDR of the per-sample messages, control-loop QoS, node main()",
    license="Apache-2.0",
)
