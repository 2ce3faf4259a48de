from setuptools import find_packages, setup

package_name = "monitoring_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Ellipsoid Graphs Team",
    maintainer_email="dev@example.com",
    description="Launcher, recorder, replay, scorer and figures for whole-system runs.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["recorder=monitoring_bringup.record.recorder_node:main", "replay=monitoring_bringup.record.replay_node:main"]},
)
