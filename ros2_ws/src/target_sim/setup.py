from setuptools import find_packages, setup

package_name = "target_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/params", ["target_sim/params/world.yaml"]),
    ],
    package_data={package_name: ["params/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Ellipsoid Graphs Team",
    maintainer_email="dev@example.com",
    description="World simulator: simulation clock, lockstep stepping, targets and tracker plants.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["world=target_sim.node:main"]},
)
