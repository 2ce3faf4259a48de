from setuptools import find_packages, setup

package_name = "ellipsoid_map"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    package_data={"ellipsoid_map": ["maps/*"]},
    include_package_data=True,
    zip_safe=False,
    maintainer="Ellipsoid Graphs Team",
    maintainer_email="dev@example.com",
    description="Free-space ellipsoid decomposition, ellipsoid graph, planning and map loading.",
    license="Apache-2.0",
)
