from glob import glob

from setuptools import find_packages, setup

package_name = 'mlmpc_bringup'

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
    description='Bring-up of the ML-MPC node graph.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'unit_container = mlmpc_bringup.container:main',
        ],
    },
)
