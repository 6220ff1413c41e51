# Phase of the hybrid energy-pumping state machine (paper Fig. 2), from thrust_optimizer.

uint8 IDLE=0           # no flip requested; motors held at zero or a safe pose
uint8 START=1          # goal accepted, checking the robot is upside down and at rest
uint8 POSE_I=2         # PD to Pose I (legs at their thrust start angles)
uint8 POSE_II=3        # PD to Pose II (the legs touch the ground, tail down)
uint8 THRUST_I=4       # maximal thrust with all legs that reach the ground
uint8 THRUST_II=5      # maximal thrust after the front legs are in flight (middle and rear)
uint8 ASCENT=6         # all legs in flight or out of thrust, pitch still rising
uint8 APEX=7           # maximum pitch reached (pitch rate crossed zero)
uint8 DESCENT=8        # falling back; PD to the fixed pre-impact pose, front leg vertical
uint8 COLLISION=9      # front-leg impact, compliance compressing
uint8 FALLBACK=10      # front-leg decompression: renewed thrust with middle and rear legs
uint8 FLIPPED=11       # pitch passed the tail-corner tip-over: the flip succeeded
uint8 ABORTED=12       # stopped: cancel, fault, too many thrusts, or bad sensor data

std_msgs/Header header
uint8 phase            # one of the constants above
string phase_name      # the constant's name, for humans and bag readers
uint32 thrust_count    # thrust phases started so far in this attempt
float64 max_pitch      # [rad] the largest pitch alpha (paper's convention) reached in this attempt
string controller      # "model_based" or "open_loop"
bool autonomous        # the attempt was started by auto_right (thrust_optimizer), not by a self_right goal
float64 mu_t           # [-] the toe friction the thrust LP uses now: the surface file's until the online fit is confident
float64 mu_t_estimate  # [-] the online fit (thrust_optimizer estimate_friction; nan: off, or no sample yet)
float64 mu_t_sigma     # [-] its 1-sigma (inf until it can be told)
uint32 mu_t_samples    # Thrust I samples in the fit
string outcome         # FLIPPED or ABORTED: why the attempt ended (the self_right result's message); else empty
