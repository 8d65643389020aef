from setuptools import find_packages, setup

package_name = 'mlmpc_opcua'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ML-MPC team',
    maintainer_email='mlmpc@example.org',
    description='The plant behind OPC UA: a plant server (asyncua) and the gateway node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gateway_node = mlmpc_opcua.gateway_node:main',
        ],
    },
)
