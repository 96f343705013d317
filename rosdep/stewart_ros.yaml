# rosdep keys that stewart_ros's package.xml uses and rosdistro does not define (or, for numba, does
# not define for Ubuntu noble; for dask and distributed, which must be one release, and tqdm, not at
# the pinned versions; for gymnasium, not at all): each installs the PyPI package of requirements.txt with pip.
# Register once, then `rosdep install` resolves them:
#   echo "yaml file://$PWD/rosdep/stewart_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-stewart-ros.list
#   rosdep update
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  fedora:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  fedora:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-tqdm-pip:
  debian:
    pip:
      packages: [tqdm]
  fedora:
    pip:
      packages: [tqdm]
  ubuntu:
    pip:
      packages: [tqdm]
python3-gymnasium-pip:
  debian:
    pip:
      packages: [gymnasium]
  fedora:
    pip:
      packages: [gymnasium]
  ubuntu:
    pip:
      packages: [gymnasium]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  fedora:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-mujoco-pip:
  debian:
    pip:
      packages: [mujoco]
  fedora:
    pip:
      packages: [mujoco]
  ubuntu:
    pip:
      packages: [mujoco]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  fedora:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
python3-rerun-sdk-pip:
  debian:
    pip:
      packages: [rerun-sdk]
  fedora:
    pip:
      packages: [rerun-sdk]
  ubuntu:
    pip:
      packages: [rerun-sdk]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  fedora:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-yourdfpy-pip:
  debian:
    pip:
      packages: [yourdfpy]
  fedora:
    pip:
      packages: [yourdfpy]
  ubuntu:
    pip:
      packages: [yourdfpy]
python3-ruff-pip:
  debian:
    pip:
      packages: [ruff]
  fedora:
    pip:
      packages: [ruff]
  ubuntu:
    pip:
      packages: [ruff]
