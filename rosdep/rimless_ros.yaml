# rosdep rules for the pip-only dependencies of rimless_ros (no key in rosdistro).
# Register once, then `rosdep install` resolves them like any other key:
#   echo "yaml file://$PWD/rosdep/rimless_ros.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-rimless_ros.list
#   rosdep update
# Versions tested: constraints/kilted.txt, constraints/jazzy.txt.
# python3-numpy, python3-scipy and python3-matplotlib are rosdistro keys
# (rosdep/python.yaml of ros/rosdistro) and are not redefined here.
python3-rerun-sdk-pip:
  debian:
    pip:
      packages: [rerun-sdk]
  ubuntu:
    pip:
      packages: [rerun-sdk]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
