from setuptools import find_packages, setup

package_name = "coordinator"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/params", ["coordinator/params/coordinator_defaults.yaml"]),
    ],
    package_data={package_name: ["params/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Ellipsoid Graphs Team",
    maintainer_email="dev@example.com",
    description="Target assignment, visit detection and staleness-ordered visiting.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["coordinator=coordinator.node:main"]},
)
