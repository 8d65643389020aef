from glob import glob

from setuptools import find_packages, setup

package_name = 'mlmpc_hmi'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['web/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ML-MPC team',
    maintainer_email='mlmpc@example.org',
    description='Operator screen: a web page fed by the graph topics; logged-in operators '
                'send the unit ISA-88 phase commands through /plant/command.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hmi_node = mlmpc_hmi.hmi_node:main',
        ],
    },
)
