# crtk_msgs/CartesianImpedance: the payload of an MTM's servo_ci (dvrk_python mtm.servo_ci).
# Written from collaborative-robotics/crtk_msgs msg/CartesianImpedance.msg.
Header header

geometry_msgs/Quaternion  force_orientation
geometry_msgs/Vector3     force_position
geometry_msgs/Quaternion  torque_orientation

crtk_msgs/CartesianImpedanceHalfPlaneGains position_positive
crtk_msgs/CartesianImpedanceHalfPlaneGains position_negative
crtk_msgs/CartesianImpedanceHalfPlaneGains orientation_positive
crtk_msgs/CartesianImpedanceHalfPlaneGains orientation_negative
