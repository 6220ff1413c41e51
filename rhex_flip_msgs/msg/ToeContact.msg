# Toe-contact and stiction estimate (toe_stiction_detector). RHex has no toe
# contact sensors: contacts follow from the leg kinematics at the estimated pitch,
# toe speeds and leg compressions from the closed chain COM - hip - leg - toe
# with the tail corner down (rhex_flip.control.contact_state).
# Pair order: 0 rear, 1 middle, 2 front. NaN where a pair does not touch.

std_msgs/Header header        # stamp: the stamp of the attitude sample used

bool[3] in_contact            # leg pair i can reach the ground (paper eq. 2) and is taken to touch it
bool rear_toe_stuck           # the rear toes stick: the optimizer uses the stuck-toe model (eq. 9-11)
float64[3] toe_speed          # [m/s] the touching toe's contact point along the ground, + forward (world x)
float64[3] toe_speed_sigma    # [m/s] its 1-sigma from the sensors' noise
float64[3] compression        # [m] radial compression of the pair's legs, > 0 shorter
string method                 # "kinematic" (toe speed) or "acceleration" (the paper's detector)
float64 evidence              # kinematic: |rear toe speed| / sigma; acceleration: pitch acceleration rise [rad/s^2]
float64 threshold             # what the evidence is compared with (stick_sigmas, or alpha_dd_jump)
