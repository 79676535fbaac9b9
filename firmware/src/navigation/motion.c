/*
 * Motion control and odometry (see swarmfw/motion.h).
 */
#include "swarmfw/motion.h"

#include <stddef.h>

#include "swarmfw/status.h"
#include "swarmfw/trig.h"

/*
 * turn32 per (raw LSB x microsecond) of the gyro at +-250 deg/s (131 LSB per deg/s [PS 6.1]):
 * 2^32 / (131 * 360 * 10^6), in Q32 (2^64 / 47 160 000 000, rounded).
 */
#define GYRO_TURN32_PER_LSB_US_Q32 391152334ull

/* Near its target a turn slows down in proportion, from 30 degrees on; a drive from 30 mm on. */
#define TURN_SLOWDOWN 357913941u /* 30 degrees in turn32 */
#define DRIVE_SLOWDOWN_UM 30000
/* Heading held while driving: duty correction per turn32 of error, as a shift. */
#define DRIVE_HEADING_GAIN_SHIFT 15
/* After the target, the motors are off and the robot coasts this many periods, still measured. */
#define COAST_PERIODS 3u

static int16_t clamp_duty(int32_t duty)
{
	return (int16_t)(duty > 32767 ? 32767 : (duty < -32767 ? -32767 : duty));
}

/* 2 pi in Q28 (relative error 3e-10). */
#define TWO_PI_Q28 1686629713ll

int64_t nav_counts_to_um(const struct nav_geometry *geom, int64_t counts)
{
	/* one count is 2 pi r / n, kept in Q16 um (a wheel of 1 m radius still fits) */
	const int64_t per_count_q16 =
		((int64_t)geom->wheel_radius_um * TWO_PI_Q28 / geom->counts_per_rev + (1 << 11)) >> 12;
	const int64_t q16 = counts * per_count_q16;
	return q16 >= 0 ? (q16 + (1 << 15)) >> 16 : -((-q16 + (1 << 15)) >> 16);
}

void nav_odometry_advance(struct nav_pose *pose, const struct nav_geometry *geom, int32_t dl,
			  int32_t dr, uint32_t heading)
{
	int32_t c;
	int32_t s;
	const int64_t d_um = nav_counts_to_um(geom, (int64_t)dl + dr) / 2;
	/* the mean heading of the period: the old one plus half the signed change */
	const uint32_t mid = pose->heading + (uint32_t)((int32_t)(heading - pose->heading) / 2);

	trig_sincos_q30(mid, &c, &s);
	pose->x_um += (int32_t)((d_um * c + (1 << 29)) >> 30);
	pose->y_um += (int32_t)((d_um * s + (1 << 29)) >> 30);
	pose->heading = heading;
}

uint32_t nav_rim_range_um(int32_t x_um, int32_t y_um, uint32_t axis, uint32_t half_fov,
			  uint32_t plate_x_um, uint32_t plate_y_um)
{
	/* the edges x = 0, x = X, y = 0, y = Y: outward normals 180, 0, 270, 90 degrees */
	const uint32_t normal[4] = {0x80000000u, 0u, 0xC0000000u, 0x40000000u};
	const int64_t dist[4] = {(int64_t)x_um, (int64_t)plate_x_um - x_um, (int64_t)y_um,
				 (int64_t)plate_y_um - y_um};
	uint64_t best = UINT32_MAX;

	for (uint32_t e = 0; e < 4u; e++) {
		const uint64_t d = dist[e] > 0 ? (uint64_t)dist[e] : 0u;
		const int32_t off = (int32_t)(normal[e] - axis);
		const uint32_t delta = off < 0 ? (uint32_t)(-(int64_t)off) : (uint32_t)off;
		uint64_t r;
		if (delta <= half_fov) {
			r = d;
		} else if (delta - half_fov < 0x40000000u) {
			int32_t c;
			int32_t s;
			trig_sincos_q30(delta - half_fov, &c, &s);
			if (c <= 0) {
				continue;
			}
			r = (d << 30) / (uint64_t)c; /* d < 2^32: no overflow */
		} else {
			continue;
		}
		best = r < best ? r : best;
	}
	return (uint32_t)(best > UINT32_MAX ? UINT32_MAX : best);
}

void motion_config_default(struct motion_config *cfg, const struct nav_geometry *geom)
{
	if (cfg == NULL || geom == NULL) {
		return;
	}
	*cfg = (struct motion_config){
		.geometry = *geom,
		.period_us = 10000u,
		.drive_duty = 13107,  /* 40 % */
		.turn_duty = 11469,   /* 35 % */
		.duty_min = 4915,     /* 15 % */
		.heading_tolerance = 2u * TRIG_TURN32_PER_DEGREE,
		.stall_timeout_us = 1000000u,
	};
}

static bool config_ok(const struct motion_config *cfg)
{
	const struct nav_geometry *g = &cfg->geometry;
	return g->wheel_radius_um > 0u && g->wheel_base_um > 0u && g->counts_per_rev > 0u &&
	       cfg->period_us >= 1000u && cfg->drive_duty > 0 && cfg->turn_duty > 0 &&
	       cfg->duty_min >= 0 && cfg->duty_min <= cfg->drive_duty &&
	       cfg->duty_min <= cfg->turn_duty && cfg->heading_tolerance > 0u &&
	       cfg->stall_timeout_us > cfg->period_us;
}

int32_t motion_init(struct motion *m, const struct hal *hal, struct mpu6050_dev *imu,
		    const struct motion_config *cfg, const struct nav_pose *pose)
{
	if (m == NULL || hal == NULL || imu == NULL || cfg == NULL || pose == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (!config_ok(cfg)) {
		return FW_ERR_CONFIG;
	}
	*m = (struct motion){.hal = hal, .imu = imu, .cfg = *cfg, .state = MOTION_IDLE, .pose = *pose};
	return FW_OK;
}

void motion_pose_set(struct motion *m, const struct nav_pose *pose)
{
	if (m != NULL && pose != NULL) {
		m->pose = *pose;
	}
}

static int32_t motors_set(struct motion *m, int16_t left, int16_t right)
{
	int32_t rc = hal_motor_pwm_set(m->hal, HAL_MOTOR_LEFT, left);
	if (rc == FW_OK) {
		rc = hal_motor_pwm_set(m->hal, HAL_MOTOR_RIGHT, right);
	}
	if (rc != FW_OK) {
		(void)hal_logf(m->hal, HAL_LOG_ERROR, "motion: motor duty failed (%d)", rc);
	}
	return rc;
}

static int32_t encoders_read(struct motion *m, int32_t *count)
{
	int32_t rc = hal_encoder_read(m->hal, HAL_MOTOR_LEFT, &count[0]);
	if (rc == FW_OK) {
		rc = hal_encoder_read(m->hal, HAL_MOTOR_RIGHT, &count[1]);
	}
	if (rc != FW_OK) {
		(void)hal_logf(m->hal, HAL_LOG_ERROR, "motion: encoder read failed (%d)", rc);
	}
	return rc;
}

/* Every manoeuvre runs the gyro stream and starts from the encoders' counts now. */
static int32_t manoeuvre_begin(struct motion *m, uint32_t state, uint64_t now_us)
{
	int32_t rc = FW_OK;

	if (m->imu->state != MPU6050_STATE_STREAMING) {
		rc = mpu6050_gyro_stream_start(m->imu);
	}
	if (rc == FW_OK) {
		rc = encoders_read(m, m->enc_last);
	}
	if (rc != FW_OK) {
		return rc;
	}
	m->state = state;
	m->next_us = now_us + m->cfg.period_us;
	m->progress_us[0] = now_us;
	m->progress_us[1] = now_us;
	m->turn_best_us = now_us;
	m->turn_best = UINT32_MAX;
	m->heading_num = 0;
	m->bias_sum = 0;
	m->bias_count = 0u;
	m->coast_periods = 0u;
	m->travelled_um = 0;
	return FW_OK;
}

int32_t motion_turn_to(struct motion *m, uint32_t heading, uint64_t now_us)
{
	if (m == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	m->target_heading = heading;
	return manoeuvre_begin(m, MOTION_TURN, now_us);
}

static int32_t drive_begin(struct motion *m, uint32_t distance_um, int32_t direction,
			   uint64_t now_us)
{
	if (m == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	m->target_heading = m->pose.heading;
	m->target_um = distance_um;
	m->direction = direction;
	return manoeuvre_begin(m, MOTION_DRIVE, now_us);
}

int32_t motion_drive(struct motion *m, uint32_t distance_um, uint64_t now_us)
{
	return drive_begin(m, distance_um, 1, now_us);
}

int32_t motion_reverse(struct motion *m, uint32_t distance_um, uint64_t now_us)
{
	return drive_begin(m, distance_um, -1, now_us);
}

int32_t motion_stop(struct motion *m, uint32_t settle_us, uint64_t now_us)
{
	if (m == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t rc = motors_set(m, 0, 0);
	if (rc == FW_OK) {
		rc = manoeuvre_begin(m, MOTION_SETTLE, now_us);
	}
	m->settle_until_us = now_us + settle_us;
	return rc;
}

/*
 * The heading change of `count` gyro samples whose raw rates sum to `sum`, bias removed, over
 * the sample period: in Q24 turn32 (accumulated with its remainder in heading_num).
 */
static uint32_t gyro_integrate(struct motion *m, int32_t sum, uint32_t count)
{
	const int64_t x = ((int64_t)sum * 256 - (int64_t)count * m->bias_q8) *
			  (int64_t)m->imu->rate.period_us; /* Q8 LSB us, |x| < 2^45 */
	const uint64_t ax = (uint64_t)(x < 0 ? -x : x);
	/* ax * C / 2^16 in two halves: no product exceeds 64 bits */
	const uint64_t q24 = ((ax >> 32) * GYRO_TURN32_PER_LSB_US_Q32 << 16) +
			     (((ax & 0xFFFFFFFFull) * GYRO_TURN32_PER_LSB_US_Q32) >> 16);
	m->heading_num += x < 0 ? -(int64_t)q24 : (int64_t)q24;
	const int64_t whole = m->heading_num >> 24; /* floor: the remainder stays in [0, 2^24) */
	m->heading_num -= whole * ((int64_t)1 << 24);
	return (uint32_t)whole;
}

/* A turn whose heading error has not come MOTION_TURN_PROGRESS nearer its target for the
 * stall timeout: the wheels turn (or they would have stalled), the body does not. */
static bool turn_stalled(struct motion *m, uint64_t now_us)
{
	const int32_t err = (int32_t)(m->target_heading - m->pose.heading);
	const uint32_t abs_err = err < 0 ? (uint32_t)(-(int64_t)err) : (uint32_t)err;

	if (m->state != MOTION_TURN) {
		return false;
	}
	if (m->turn_best == UINT32_MAX || abs_err + MOTION_TURN_PROGRESS <= m->turn_best) {
		m->turn_best = abs_err;
		m->turn_best_us = now_us;
		return false;
	}
	return now_us - m->turn_best_us >= m->cfg.stall_timeout_us;
}

static bool wheel_stalled(struct motion *m, uint32_t wheel, int32_t moved, int16_t duty,
			  uint64_t now_us)
{
	if (moved != 0 || duty == 0) {
		m->progress_us[wheel] = now_us;
		return false;
	}
	return now_us - m->progress_us[wheel] >= m->cfg.stall_timeout_us;
}

/* The duties of this period for the current manoeuvre; false when its target is reached. */
static bool duties_of(const struct motion *m, int16_t *left, int16_t *right)
{
	const struct motion_config *c = &m->cfg;
	const int32_t err = (int32_t)(m->target_heading - m->pose.heading);

	if (m->state == MOTION_TURN) {
		const uint32_t abs_err = err < 0 ? (uint32_t)(-(int64_t)err) : (uint32_t)err;
		if (abs_err <= c->heading_tolerance) {
			return false;
		}
		int32_t duty = abs_err >= TURN_SLOWDOWN
				       ? c->turn_duty
				       : (int32_t)((int64_t)c->turn_duty * abs_err / TURN_SLOWDOWN);
		duty = duty < c->duty_min ? c->duty_min : duty;
		*left = clamp_duty(err > 0 ? -duty : duty); /* counter-clockwise: right wheel forward */
		*right = clamp_duty(err > 0 ? duty : -duty);
		return true;
	}
	const int64_t left_um = m->target_um - m->direction * m->travelled_um;
	if (left_um <= 0) {
		return false;
	}
	int32_t duty = left_um >= DRIVE_SLOWDOWN_UM
			       ? c->drive_duty
			       : (int32_t)((int64_t)c->drive_duty * left_um / DRIVE_SLOWDOWN_UM);
	duty = duty < c->duty_min ? c->duty_min : duty;
	/* the same correction turns the robot the same way forwards and backwards */
	const int32_t correction = err >> DRIVE_HEADING_GAIN_SHIFT;
	*left = clamp_duty(m->direction * duty - correction);
	*right = clamp_duty(m->direction * duty + correction);
	return true;
}

static int32_t manoeuvre_end(struct motion *m, int32_t outcome)
{
	int32_t rc = motors_set(m, 0, 0);
	if (rc == FW_OK) {
		rc = mpu6050_record_stop(m->imu);
	}
	m->state = MOTION_IDLE;
	if (outcome == FW_ERR_TIMEOUT) {
		m->stalls++;
	}
	return rc != FW_OK ? rc : outcome;
}

int32_t motion_halt(struct motion *m)
{
	if (m == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (m->state == MOTION_IDLE) {
		return motors_set(m, 0, 0);
	}
	return manoeuvre_end(m, FW_OK);
}

int32_t motion_step(struct motion *m, uint64_t now_us, uint64_t *wake_us)
{
	int32_t sum = 0;
	uint32_t count = 0u;
	int32_t enc[2];
	int16_t left = 0;
	int16_t right = 0;

	if (m == NULL || wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (m->state == MOTION_IDLE) {
		return FW_OK;
	}
	if (now_us < m->next_us) {
		*wake_us = m->next_us < *wake_us ? m->next_us : *wake_us;
		return FW_ERR_BUSY;
	}
	int32_t rc = mpu6050_gyro_stream_read(m->imu, &sum, &count);
	if (rc == FW_ERR_OVERFLOW) {
		m->stream_restarts++; /* a stretch of the heading is lost: the next fix corrects it */
		rc = FW_OK;
	}
	if (rc == FW_OK) {
		rc = encoders_read(m, enc);
	}
	if (rc != FW_OK) {
		return rc;
	}
	const int32_t dl = enc[0] - m->enc_last[0];
	const int32_t dr = enc[1] - m->enc_last[1];
	m->enc_last[0] = enc[0];
	m->enc_last[1] = enc[1];

	if (m->state == MOTION_SETTLE) {
		/* at rest: what the gyro reads is its bias */
		m->bias_sum += sum;
		m->bias_count += count;
		if (now_us >= m->settle_until_us) {
			if (m->bias_count > 0u) {
				m->bias_q8 = (int32_t)(m->bias_sum * 256 / (int64_t)m->bias_count);
			}
			return manoeuvre_end(m, FW_OK);
		}
	} else {
		const uint32_t heading = m->pose.heading + gyro_integrate(m, sum, count);
		nav_odometry_advance(&m->pose, &m->cfg.geometry, dl, dr, heading);
		m->travelled_um += nav_counts_to_um(&m->cfg.geometry, (int64_t)dl + dr) / 2;
		if (!duties_of(m, &left, &right)) {
			/* target reached: motors off, the robot coasts, still measured, then done */
			if (m->coast_periods++ >= COAST_PERIODS) {
				return manoeuvre_end(m, FW_OK);
			}
		}
		if (wheel_stalled(m, 0, dl, left, now_us) || wheel_stalled(m, 1, dr, right, now_us)) {
			(void)hal_logf(m->hal, HAL_LOG_WARNING, "motion: a wheel stalled, stuck");
			return manoeuvre_end(m, FW_ERR_TIMEOUT);
		}
		if (m->coast_periods == 0u && turn_stalled(m, now_us)) {
			(void)hal_logf(m->hal, HAL_LOG_WARNING, "motion: the turn comes no nearer, stuck");
			return manoeuvre_end(m, FW_ERR_TIMEOUT);
		}
		rc = motors_set(m, left, right);
		if (rc != FW_OK) {
			return rc;
		}
	}
	m->next_us = now_us + m->cfg.period_us;
	*wake_us = m->next_us < *wake_us ? m->next_us : *wake_us;
	return FW_ERR_BUSY;
}
