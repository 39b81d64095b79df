"""Example systems of the paper (§V) and of its 3D extension (§III-D), built with the public
constructors only — the boxes from model files (`models/`, `multibody.from_multibody`)."""
from . import balancing_robot as _robot, wall_pendulum as _pendulum
from .balancing_robot import balancing_robot
from .bean_bag import bean_bag
from .bean_bag_3d import bean_bag_3d
from .boxes import box_3d, planar_box
from .perching_glider import perching_glider, unsafe_sets as glider_unsafe_sets
from .rimless_wheel import rimless_wheel
from .stool import stool, stool_slices
from .wall_pendulum import wall_pendulum

EXAMPLES = {"bean-bag": bean_bag, "rimless-wheel": rimless_wheel,
            "perching-glider": perching_glider, "balancing-robot": balancing_robot,
            "wall-pendulum": wall_pendulum, "bean-bag-3d": bean_bag_3d, "stool": stool,
            "planar-box": planar_box, "box-3d": box_3d}
UNSAFE_SETS = {"perching-glider": glider_unsafe_sets}   # example → (system → {name: [u ≥ 0]})
INITIAL_CONTROLLERS = {"balancing-robot": _robot.pd_controller,      # Algorithm 1's start
                       "wall-pendulum": _pendulum.pd_controller}
SLICES = {"stool": stool_slices,     # example → (system → slice specs for plot.save_slices)
          "balancing-robot": _robot.robot_slices}

__all__ = ["balancing_robot", "bean_bag", "bean_bag_3d", "box_3d", "perching_glider",
           "planar_box", "rimless_wheel", "stool", "wall_pendulum", "EXAMPLES", "UNSAFE_SETS",
           "INITIAL_CONTROLLERS", "SLICES"]
