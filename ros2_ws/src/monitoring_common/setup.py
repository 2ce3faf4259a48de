from setuptools import find_packages, setup

package_name = "monitoring_common"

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
    description="Interface layer: topic contract, message codecs, QoS, sim time, executor and node plumbing.",
    license="Apache-2.0",
)
