from glob import glob

from setuptools import find_packages, setup

package_name = 'gaitnet_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*')),
        ('share/' + package_name + '/layouts', glob('layouts/*')),
    ],
    package_data={package_name: ['py.typed']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GaitNet developers',
    maintainer_email='dev@gaitnet.dev',
    description=(
        'Bring-up, demo and a ros2 command-line subset (run, topic, interface, node, bag) '
        'for machines without ros2cli.'
    ),
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'bringup = gaitnet_tools.bringup:main',
            'demo = gaitnet_tools.demo:main',
            'foxglove_bridge = gaitnet_tools.foxglove_bridge:main',
        ],
    },
)
