"""ament_python build script of the example downstream package lmg_monitor."""

from setuptools import find_packages, setup

package_name = 'lmg_monitor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='los_mpc_guidance maintainers',
    maintainer_email='maintainers@los-mpc-guidance.invalid',
    description='Example user stack of los_mpc_guidance: a cross-track error alarm.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},  # colcon test runs pytest
    entry_points={'console_scripts': ['xte_monitor = lmg_monitor.monitor_node:main']},
)
