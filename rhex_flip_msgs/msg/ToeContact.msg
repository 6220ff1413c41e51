# Toe-contact and stiction estimate (toe_stiction_detector). RHex has no toe
# contact sensors: contacts follow from the leg kinematics at the estimated pitch.
# Pair order: 0 rear, 1 middle, 2 front.

std_msgs/Header header        # stamp: the stamp of the attitude sample used

bool[3] in_contact            # leg pair i can reach the ground (paper eq. 2) and is taken to touch it
bool rear_toe_stuck           # the rear toes stick: the optimizer uses the stuck-toe model (eq. 9-11)
float64 evidence              # [rad/s^2] detector evidence: rise of filtered pitch acceleration since arming
float64 threshold             # [rad/s^2] the surface's threshold the evidence is compared with
