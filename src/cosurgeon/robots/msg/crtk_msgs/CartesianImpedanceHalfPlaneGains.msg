# crtk_msgs/CartesianImpedanceHalfPlaneGains: one half-plane's gains in a CartesianImpedance.
# Written from collaborative-robotics/crtk_msgs msg/CartesianImpedanceHalfPlaneGains.msg.
geometry_msgs/Vector3 p
geometry_msgs/Vector3 d
geometry_msgs/Vector3 bias
geometry_msgs/Vector3 deadband
