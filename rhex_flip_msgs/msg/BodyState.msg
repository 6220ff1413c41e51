# Simulator ground truth (rhex_sim only: the real robot has no such sensor).
# Planar quantities in the sagittal plane, paper's convention (docs/CONVENTIONS.md).
# Pair order: 0 rear, 1 middle, 2 front.

std_msgs/Header header               # stamp: sim time of the state; frame_id: the world frame

float64 pitch                        # [rad] alpha: midline above the horizontal, nose-up positive
float64 pitch_rate                   # [rad/s] alpha_dot
geometry_msgs/Point position         # [m] body COM in the world frame (REP-103: x forward, z up)
geometry_msgs/Vector3 velocity       # [m/s] body COM velocity in the world frame
geometry_msgs/Vector3 angular_velocity  # [rad/s] body angular velocity in the world frame

float64 tail_normal_force            # [N] normal ground force on the body (tail corner), 0 when lifted
bool tail_contact                    # the body touches the ground
bool[3] toe_contact                  # some toe of the pair touches the ground
bool[3] toe_stuck                    # a touching toe of the pair has (near) zero tangential speed
float64[3] toe_slip_velocity         # [m/s] mean forward (world x) speed of the pair's touching toes, 0 if none
float64[3] leg_compression           # [m] mean radial compression of the pair's two legs, > 0 shorter
float64 energy                       # [J] kinetic + potential energy of the robot (potential from the resting COM height)
