from glob import glob

from setuptools import find_packages, setup

package_name = 'mlmpc_controller'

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
    description='ML-MPC node: solves the ML-MPC QP with OSQP each sample and publishes the input; takes theta_hat / d_hat updates over a service.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mpc_node = mlmpc_controller.mpc_node:main',
        ],
    },
)
