from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(
    **generate_distutils_setup(
        packages=["operator_station", "operator_station.call"], package_dir={"": "src"}
    )
)
