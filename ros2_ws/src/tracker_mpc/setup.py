from setuptools import find_packages, setup

package_name = "tracker_mpc"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["tracker_mpc/config/default.yaml"]),
    ],
    package_data={package_name: ["config/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=False,  # the default params YAML is read next to the package
    maintainer="Ellipsoid Graphs Team",
    maintainer_email="dev@example.com",
    description="Collocation MPC with switching ellipsoid constraints and one controller node per tracker.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["tracker_mpc=tracker_mpc.node:main"]},
)
