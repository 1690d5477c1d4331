from glob import glob

from setuptools import find_packages, setup

package_name = 'gaitnet_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*')),
    ],
    package_data={package_name: ['py.typed']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GaitNet developers',
    maintainer_email='dev@gaitnet.dev',
    description='MuJoCo Go1 simulator on void-grid terrain: a ROS-free core and the sim node.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'sim = gaitnet_sim.node:main',
            'urdf = gaitnet_sim.urdf:main',
        ],
    },
)
