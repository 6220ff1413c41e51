# PWM duty command for RHex's six hip motors (duty_mapper -> motor drivers / rhex_sim).
#
# Hip order, used by every per-motor array of rhex_flip (see docs/CONVENTIONS.md):
#   0 rear_left, 1 rear_right, 2 middle_left, 3 middle_right, 4 front_left, 5 front_right
# motor k drives leg pair k // 2 (0 rear, 1 middle, 2 front).

std_msgs/Header header   # stamp: the time the command was computed; frame_id unused

# [-1, 1] signed duty factor of each H-bridge: the armature sees duty * battery voltage.
# Positive duty drives positive hip torque (counter-clockwise about the robot's
# +y axis, docs/CONVENTIONS.md). Receivers reject NaN, Inf and |duty| > 1.
float64[6] duty
