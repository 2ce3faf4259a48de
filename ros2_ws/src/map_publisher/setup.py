from setuptools import find_packages, setup

package_name = "map_publisher"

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
    description="The map node: decompose a map file and publish obstacles, ellipsoids and graph, latched.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["map_node=map_publisher.node:main"]},
)
