"""ament_python build script for los_mpc_guidance (colcon build, or pip install .)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'los_mpc_guidance'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/tuning', glob('config/tuning/*.yaml')),
        ('share/' + package_name + '/config/campaigns', glob('config/campaigns/*.yaml')),
        ('share/' + package_name + '/config/vessels', glob('config/vessels/*.yaml')),
        ('share/' + package_name + '/config/routes', glob('config/routes/*.yaml')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.json')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='los_mpc_guidance maintainers',
    maintainer_email='maintainers@los-mpc-guidance.invalid',
    description='MPC-based optimal LOS path following for underactuated vessels (ROS 2 Jazzy).',
    license='Apache-2.0',
    # colcon test runs pytest when the package has a test dependency on it; setuptools >= 72
    # no longer knows `tests_require`, colcon also reads the `test` extra
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            # ROS 2 nodes (ros2 run los_mpc_guidance <name>)
            'vessel_plant = los_mpc_guidance.nodes.vessel_plant:main',
            'autopilot = los_mpc_guidance.nodes.autopilot:main',
            'mpc_planner = los_mpc_guidance.nodes.mpc_planner:main',
            'mcap_recorder = los_mpc_guidance.nodes.mcap_recorder:main',
            # tools for people
            'los_mpc_paper = los_mpc_guidance.tools.paper_experiment:main',
            'los_mpc_benchmark = los_mpc_guidance.tools.benchmark:main',
            'los_mpc_bag = los_mpc_guidance.tools.bag_cli:main',
            'los_mpc_stack_bench = los_mpc_guidance.tools.stack_bench:main',
            'los_mpc_recorder_bench = los_mpc_guidance.tools.recorder_bench:main',
            'los_mpc_fuzz = los_mpc_guidance.tools.fuzz:main',
            'los_mpc_tune = los_mpc_guidance.tools.tune:main',
            'los_mpc_campaign = los_mpc_guidance.tools.campaign:main',
            'los_mpc_route_study = los_mpc_guidance.tools.route_study:main',
            'los_mpc_vessel_study = los_mpc_guidance.tools.vessel_study:main',
            'los_mpc_perf = los_mpc_guidance.tools.perf:main',
        ],
        # the pytest plugin of the public testing API (los_mpc_guidance.testing)
        'pytest11': ['los_mpc_guidance = los_mpc_guidance.testing.plugin'],
    },
)
