from glob import glob

from setuptools import find_packages, setup

package_name = 'erm_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        # robot descriptions (docs/robots.md) with their URDFs beside them
        ('share/' + package_name + '/config/robots',
         sorted(glob('config/robots/*.yaml') + glob('config/robots/*.urdf')
                + glob('config/robots/LICENSE*'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='erm_planner maintainers',
    maintainer_email='erm_planner@example.com',
    description='Contact-implicit trajectory planning under terrain uncertainty '
                '(reference / ERM / worst-case) with ROS 2 nodes.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'erm-plan = erm_planner.cli:main',
            'planner_node = erm_planner.ros.planner_node:main',
            'simulator_node = erm_planner.ros.simulator_node:main',
        ],
    },
)
