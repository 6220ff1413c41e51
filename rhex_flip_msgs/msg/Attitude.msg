# Body attitude from the attitude estimator (gyro quaternion integration with
# kinematic resets). Pitch values use the paper's convention: alpha is the angle
# of the body midline (tail -> nose) above the horizontal, positive nose-up
# (docs/CONVENTIONS.md; the opposite sign of a REP-103 pitch about world +y).

std_msgs/Header header                     # stamp: the IMU sample's stamp; frame_id: the world frame
geometry_msgs/Quaternion orientation       # base_link in the world frame (REP-103, x y z w)

float64 pitch                 # [rad] alpha, paper's convention
float64 pitch_rate            # [rad/s] alpha_dot
float64 pitch_acceleration    # [rad/s^2] alpha_dd, low-pass filtered derivative of alpha_dot

bool kinematic_reset          # true on the sample where pitch was reset from leg kinematics
geometry_msgs/Vector3 gyro_bias   # [rad/s] estimated gyro bias in base_link (REP-145 imu frame)

# Body (COM) velocity in the world frame, the accelerometer integrated since the last rest
# (zero at rest; rhex_flip.control.inertial_velocity), and its 1-sigma per axis from the IMU data sheet.
geometry_msgs/Vector3 velocity   # [m/s]
float64 velocity_sigma           # [m/s]
bool at_rest                     # the IMU has been still for rest_time: bias learnt, velocity zeroed

# Body (COM) acceleration in the world frame: the specific force less its value at rest (what the velocity
# integrates).
geometry_msgs/Vector3 acceleration  # [m/s^2]
