/*
 * Motion of the differential-drive robot: turn to a heading with the gyro, drive a distance
 * with the encoders, stop and settle, and the odometry that keeps the pose estimate between
 * position fixes (paper §IV-C: "turning to the required heading and moving the required
 * distance using the onboard gyroscope and wheel encoders").
 *
 * Units. Positions in micrometres (int32: +-2147 m), headings in turn32 (swarmfw/trig.h: 2^32
 * is one turn, counter-clockwise from +x). Wheel distance from the encoders: one count is
 * 2 pi r / counts_per_rev; heading from the MPU6050's gyro stream (z rate integrated sample by
 * sample, its bias measured while the robot settles); position by dead reckoning along the
 * mean heading of each control period.
 *
 * The controller never blocks: a command starts a manoeuvre, motion_step() runs one control
 * period (read the gyro stream and the encoders, update the pose, set the motor duties) and
 * says when it wants the next one; FW_OK once the manoeuvre is over (motors off and, after a
 * stop, the settle time passed). A wheel that does not turn for stall_timeout_us while its
 * motor is driven, or a turn whose heading comes no nearer its target (by MOTION_TURN_PROGRESS)
 * for that long (the wheels turn, the body does not: held, or slipping), is FW_ERR_TIMEOUT:
 * the robot is stuck (the caller decides what then).
 */
#ifndef SWARMFW_MOTION_H
#define SWARMFW_MOTION_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/hal.h"
#include "swarmfw/mpu6050.h"

struct nav_pose {
	int32_t x_um;
	int32_t y_um;
	uint32_t heading; /* turn32 */
};

struct nav_geometry {
	uint32_t wheel_radius_um; /* r */
	uint32_t wheel_base_um;   /* distance between the two wheels' contact points */
	uint32_t counts_per_rev;  /* encoder counts per wheel revolution (the paper's robot: 12) */
};

/*
 * Dead reckoning over one control period: the wheels turned dl and dr counts, the heading went
 * from pose->heading to `heading`. The robot is moved by the mean of the two wheels' distance
 * along the mean heading. Pure arithmetic.
 */
void nav_odometry_advance(struct nav_pose *pose, const struct nav_geometry *geom, int32_t dl,
			  int32_t dr, uint32_t heading);

/* Distance (um) of `counts` encoder counts of one wheel, rounded to nearest. */
int64_t nav_counts_to_um(const struct nav_geometry *geom, int64_t counts);

/*
 * Where a range sensor at (x_um, y_um), looking along `axis` (turn32) with a cone of half
 * angle `half_fov` (turn32, below a quarter turn), sees the rim of the plate [0, plate_x_um] x
 * [0, plate_y_um]: the least distance, over the rays of the cone, to an edge line ahead (um,
 * rounded down). An edge whose outward normal lies inside the cone is seen at its
 * perpendicular distance, another at its distance along the cone's edge ray nearest to the
 * normal (d / cos of the angle between them), an edge behind not at all. A sensor past an
 * edge is at 0 from it. UINT32_MAX when no edge lies ahead (not on a plate).
 */
uint32_t nav_rim_range_um(int32_t x_um, int32_t y_um, uint32_t axis, uint32_t half_fov,
			  uint32_t plate_x_um, uint32_t plate_y_um);

/* A turn that gains less than this (turn32, 1 degree) on its target in stall_timeout_us is stuck. */
#define MOTION_TURN_PROGRESS 11930465u

struct motion_config {
	struct nav_geometry geometry;
	uint32_t period_us;         /* control period while moving */
	int16_t drive_duty;         /* duty of both wheels driving straight, 1..32767 */
	int16_t turn_duty;          /* duty of a turn in place far from its target, 1..32767 */
	int16_t duty_min;           /* the least duty that still turns a wheel (the dead band) */
	int16_t reserved;
	uint32_t heading_tolerance; /* turn32: a turn is done within this of its target */
	uint32_t stall_timeout_us;  /* a driven wheel that does not turn this long: stuck */
};

enum motion_state {
	MOTION_IDLE = 0,
	MOTION_TURN = 1,
	MOTION_DRIVE = 2,
	MOTION_SETTLE = 3, /* motors off, waiting; the gyro bias is measured meanwhile */
};

struct motion {
	const struct hal *hal;
	struct mpu6050_dev *imu;
	struct motion_config cfg;
	uint32_t state;           /* enum motion_state */
	struct nav_pose pose;     /* the estimate */
	int32_t enc_last[2];      /* encoder counts at the last control period */
	uint32_t target_heading;  /* TURN, and the heading held while driving */
	int64_t target_um;        /* DRIVE: distance to go from the start */
	int64_t travelled_um;     /* DRIVE: distance done (negative while reversing) */
	int32_t direction;        /* DRIVE: 1 forward, -1 backwards */
	int64_t heading_num;      /* gyro integration remainder (see motion.c) */
	int32_t bias_q8;          /* gyro z bias, raw LSB x 256, measured at rest */
	int64_t bias_sum;         /* SETTLE: sum and count of the raw rates at rest */
	uint32_t bias_count;
	uint32_t coast_periods;   /* periods since the target was reached, motors off */
	uint64_t next_us;         /* the next control period */
	uint64_t settle_until_us;
	uint64_t progress_us[2];  /* when each wheel last turned (stall detection) */
	uint64_t turn_best_us;    /* TURN: when the heading error last came nearer the target */
	uint32_t turn_best;       /* ... and that error, turn32 */
	uint32_t stalls;          /* manoeuvres that ended stuck */
	uint32_t stream_restarts; /* gyro samples lost (FIFO overflows) */
};

/* Defaults for `geom`: 10 ms, drive 40 %, turn 35 %, least duty 15 % (above the world's 8 %
 * dead band, host/robot_params.toml: a duty at the dead band turns no wheel and stalls), 2
 * degrees, 1 s stall timeout. */
void motion_config_default(struct motion_config *cfg, const struct nav_geometry *geom);

/* Checks cfg (FW_ERR_CONFIG) and prepares `m` at `pose`; no bus traffic. */
int32_t motion_init(struct motion *m, const struct hal *hal, struct mpu6050_dev *imu,
		    const struct motion_config *cfg, const struct nav_pose *pose);

/* A position fix: the estimate becomes `pose` (the heading too). */
void motion_pose_set(struct motion *m, const struct nav_pose *pose);

/*
 * Start a manoeuvre at `now_us`: turn in place to `heading`, drive `distance_um` straight on
 * (holding the current heading), the same backwards (motion_reverse), or stop the motors and
 * stand still for `settle_us`. Each replaces the manoeuvre in progress. Returns FW_OK,
 * FW_ERR_STATE when the IMU's gyro stream cannot start (a record runs), or the bus error.
 */
int32_t motion_turn_to(struct motion *m, uint32_t heading, uint64_t now_us);
int32_t motion_drive(struct motion *m, uint32_t distance_um, uint64_t now_us);
int32_t motion_reverse(struct motion *m, uint32_t distance_um, uint64_t now_us);
int32_t motion_stop(struct motion *m, uint32_t settle_us, uint64_t now_us);

/* Motors off at once and the manoeuvre abandoned (gyro stream stopped), state IDLE: for an
 * obstacle seen while driving. Returns FW_OK or the bus error. */
int32_t motion_halt(struct motion *m);

/*
 * One control period, if due at `now_us` (lowers *wake_us to the next). FW_ERR_BUSY while the
 * manoeuvre goes on; FW_OK when idle (the manoeuvre ended, motors off, gyro stream stopped);
 * FW_ERR_TIMEOUT when a wheel stalled (motors off, idle); a bus or IMU status on a failure.
 */
int32_t motion_step(struct motion *m, uint64_t now_us, uint64_t *wake_us);

#endif /* SWARMFW_MOTION_H */
