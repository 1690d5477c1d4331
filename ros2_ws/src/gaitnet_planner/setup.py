from glob import glob

from setuptools import find_packages, setup

package_name = 'gaitnet_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*')),
        ('share/' + package_name + '/models', glob('models/*')),
    ],
    package_data={package_name: ['py.typed']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GaitNet developers',
    maintainer_email='dev@gaitnet.dev',
    description=(
        'Footstep cost-map network, candidate post-processing and GaitNet policies: '
        'ROS-free core and the 25 Hz planner node.'
    ),
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'planner = gaitnet_planner.node:main',
        ],
    },
)
