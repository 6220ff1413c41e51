# Hip torques chosen by the maximal-thrust optimizer, with the model's prediction.
# Torques are on the leg, positive counter-clockwise in the sagittal plane
# (about world -y while upside down); negative torque thrusts the nose up.

uint8 MODEL_NONE=0            # no model: a safe (PD or zero) command, not the LP
uint8 MODEL_FREE_BODY=1       # free body, all toes sliding (paper eq. 4-6)
uint8 MODEL_SLIDING_TOES=2    # tail on the ground sliding, toes sliding (eq. 7-8)
uint8 MODEL_STUCK_REAR_TOE=3  # tail on the ground sliding, rear toe stuck (eq. 9-11)

# Bits of active_constraints: which constraints of T(q) (Definition 1) bind at tau*.
uint32 ACTIVE_TAU_LOWER_REAR=1
uint32 ACTIVE_TAU_LOWER_MIDDLE=2
uint32 ACTIVE_TAU_LOWER_FRONT=4
uint32 ACTIVE_TAU_UPPER_REAR=8
uint32 ACTIVE_TAU_UPPER_MIDDLE=16
uint32 ACTIVE_TAU_UPPER_FRONT=32
uint32 ACTIVE_TAIL_NORMAL=64      # F_zc >= 0 (eq. 15): tail about to lift
uint32 ACTIVE_TOE_REAR=128        # F_1 >= 0
uint32 ACTIVE_TOE_MIDDLE=256      # F_2 >= 0
uint32 ACTIVE_TOE_FRONT=512       # F_3 >= 0
uint32 ACTIVE_TAIL_NORMAL_SPRING=1024  # F_zc >= 0 with the legs' measured spring forces (dynamics.spring_loaded)

std_msgs/Header header      # stamp: the stamp of the state sample the command answers

float64[3] pair_torque      # [N m] per leg pair (rear, middle, front): sum of its two motors
float64[6] motor_torque     # [N m] per motor, hip order of MotorDuty

float64 predicted_pitch_acceleration  # [rad/s^2] the model's alpha_dd at these torques (paper's sign)
float64 predicted_tail_normal_force   # [N] the model's F_zc (>= 0 while the tail is down)

uint8 contact_model          # one of MODEL_*
uint32 active_constraints    # OR of ACTIVE_* bits
bool fallback                # true when the LP was infeasible or the model inconsistent and a safe command was sent
string status                # solver status or the reason for the fallback ("optimal", "infeasible", "jamming", ...)
float64 solve_time           # [s] wall time of model assembly + LP
