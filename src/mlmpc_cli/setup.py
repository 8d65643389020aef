from setuptools import find_packages, setup

package_name = 'mlmpc_cli'

# The user's commands, one module each (main(argv=None) -> exit code). They live in a
# package of their own because an ament_python package installs its console scripts in one
# place: the node packages in lib/<pkg> (for `ros2 run`), this one in bin/ (setup.cfg),
# which the workspace's setup.bash (sourced by scripts/env.sh) puts on PATH. A new command
# is one line here.
COMMANDS = {
    'mlmpc-campaign': 'campaign',
    'mlmpc-campaign-key': 'campaign_key',
    'mlmpc-host': 'host',
    'mlmpc-replay': 'replay',
    'mlmpc-inspect-logs': 'inspect_logs',
    'mlmpc-estimate': 'estimate',
    'mlmpc-benchmark-qp': 'benchmark_qp',
    'mlmpc-benchmark-graph': 'benchmark_graph',
    'mlmpc-benchmark-fleet': 'benchmark_fleet',
    'mlmpc-benchmark-rbd': 'benchmark_rbd',
    'mlmpc-benchmark-restart': 'benchmark_restart',
    'mlmpc-profile-graph': 'profile_graph',
    'mlmpc-compare-learning': 'compare_learning',
    'mlmpc-benchmark-studies': 'benchmark_studies',
    'mlmpc-command': 'command',
    'mlmpc-users': 'users',
    'mlmpc-benchmark-opcua': 'benchmark_opcua',
    'mlmpc-benchmark-hmi': 'benchmark_hmi',
    # the OPC UA site's programs, from their own package
    'mlmpc-plant-server': 'mlmpc_opcua.server',
    'mlmpc-opcua-certs': 'mlmpc_opcua.certs',
    'mlmpc-opcua-users': 'mlmpc_opcua.users',
}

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
    description='The ML-MPC command line: campaigns, batch-log tools, benchmarks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f"{name} = {module if '.' in module else f'{package_name}.{module}'}:main"
                            for name, module in COMMANDS.items()],
    },
)
