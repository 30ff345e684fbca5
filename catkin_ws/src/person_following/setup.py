from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(
    **generate_distutils_setup(
        packages=[
            "person_following",
            "person_following.control",
            "person_following.detection",
            "person_following.io",
            "person_following.ranging",
            "person_following.sim",
            "person_following.testing",
            "person_following.tools",
            "person_following.tracking",
        ],
        package_dir={"": "src"},
    )
)
