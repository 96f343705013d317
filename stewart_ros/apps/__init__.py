"""The user's commands over the layers below: ``stewart-ros`` (``cli``) with its ``bag`` verbs
(``bag_cli``) and ROS tools (``ros_cli``), the paper's experiments (``paper``, ``paper_plots``), the
Section IV demo (``demo``), the platform and workspace reports, and their progress lines."""
