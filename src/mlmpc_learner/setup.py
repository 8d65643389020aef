from glob import glob

from setuptools import find_packages, setup

package_name = 'mlmpc_learner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ML-MPC team',
    maintainer_email='mlmpc@example.org',
    description='Learner nodes: the live one records each batch to MCAP, estimates and pushes theta_hat / d_hat to the MPC; the passive one re-estimates a replay.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'learner_node = mlmpc_learner.learner_node:main',
            'passive_learner_node = mlmpc_learner.passive_node:main',
        ],
    },
)
