from setuptools import find_packages, setup

package_name = 'gaitnet_training'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    package_data={package_name: ['py.typed', 'templates/*.md']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='GaitNet developers',
    maintainer_email='dev@gaitnet.dev',
    description=(
        'Training and evaluation libraries: the PPO environment, the batched rollout engine, '
        'PPO, cost-map collection, the evaluation grid and the results report.'
    ),
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
        ],
    },
)
