"""Build script of the stewart_ros ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'stewart_ros'

# Every executable of the package, in one place.  colcon installs each of
# them into lib/stewart_ros/ (see setup.cfg), where `ros2 run stewart_ros
# <name>` looks.  Add new nodes here, e.g.
#     'simulator = stewart_ros.ros.simulator_node:main',
CONSOLE_SCRIPTS = [
    'stewart-ros = stewart_ros.cli:main',
    'simulator = stewart_ros.ros.simulator_node:main',
    'inverse_dynamics = stewart_ros.ros.inverse_dynamics_node:main',
    'trajectory_publisher = stewart_ros.ros.trajectory_publisher_node:main',
    'rerun_viz = stewart_ros.ros.rerun_viz_node:main',
]

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        ('share/' + PACKAGE_NAME + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE_NAME + '/msg_docs', sorted(glob('msg_docs/*.md'))),
        ('share/' + PACKAGE_NAME + '/launch', sorted(glob('launch/*.launch.py'))),
        ('share/' + PACKAGE_NAME + '/rviz', sorted(glob('rviz/*.rviz'))),
        # The screenshot script, installed without its node_modules (`npm ci` there fetches them).
        ('share/' + PACKAGE_NAME + '/browser', ['tools/browser/screenshot.js', 'tools/browser/package.json',
                                                'tools/browser/package-lock.json']),
    ],
    install_requires=['numpy', 'numba', 'scipy', 'pyyaml', 'matplotlib', 'rerun-sdk', 'rosbags', 'dask',
                      'distributed', 'tqdm', 'gymnasium'],
    # setuptools ignores tests_require; `pip install .[test]` uses this.
    extras_require={'test': ['pytest', 'hypothesis', 'mujoco', 'mcap', 'mcap-ros2-support', 'psutil',
                             'yourdfpy']},
    zip_safe=True,
    maintainer='Stewart ROS maintainers',
    maintainer_email='maintainers@stewart-ros.org',
    description='Simulation of a Stewart platform with ROS 2 nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': CONSOLE_SCRIPTS,
        # The environment-plugin group of gym 0.22+ and gymnasium before 1.0 (gymnasium 1.x does not read
        # it: `import stewart_ros.envs`, or make("stewart_ros.envs:stewart_ros/Track-v0"), registers them).
        'gymnasium.envs': ['stewart_ros = stewart_ros.envs.registration:register_envs'],
    },
)
