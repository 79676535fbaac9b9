/*
 * The explore mission (see missions/explore.h): Algorithm 1's loop as a table of phases.
 *
 *   imu_boot -> sync -> settle -> record -> process -> share -> select -+-> aim -> drive -> locate
 *                         ^                                             |     ^      |       |
 *                         |                                     (none: done)  |   obstacle   |
 *                         |                                                   | avoid_turn   |
 *                         |                                                   | avoid_drive -+
 *                         +---------------- arrived -------- locate <---------+   stall: backoff
 *
 * locate takes a fix after every leg and decides: arrived (sample here), another leg toward the
 * target, or a new selection from where the robot stands (replan).
 */
#include "missions/explore.h"
#include "missions/inspect.h"

#include <stddef.h>

#include "core/robot.h"
#include "missions/mission.h"
#include "swarmfw/status.h"
#include "swarmfw/tof_array.h"
#include "swarmfw/trig.h"

/* Beacons the clock must have taken before swarm time means anything, and how long the robot
 * waits for them at most (then the samples carry its own clock). */
#define SYNC_BEACONS_MIN 2u
#define SYNC_WINDOW_US 5000000u
/* Position requests are repeated this often while unanswered. */
#define FIX_RETRY_US 200000u
/* Random access: a position request and a sample broadcast go out after a random delay of up
 * to this long (robots that boot together would otherwise keep sending in the same
 * microsecond, where listening before talking cannot tell: their frames collide). */
#define FIX_JITTER_US 20000u
#define SHARE_JITTER_US 50000u
/* A leg that should have moved the robot at least this far and moved it less than a quarter
 * of that is a stuck event (the wheels turned, the robot did not: boxed in). */
#define STUCK_LEG_MIN_UM 40000u

enum explore_phase {
	PH_IMU_BOOT = 0,
	PH_SYNC,
	PH_SETTLE,
	PH_RECORD,
	PH_PROCESS,
	PH_SHARE,
	PH_SELECT,
	PH_AIM,
	PH_DRIVE,
	PH_AVOID_TURN,
	PH_AVOID_DRIVE,
	PH_BACKOFF,
	PH_LOCATE,
};

static struct fw_explore *state(struct fw_robot *robot)
{
	return &robot->m.explore;
}

static uint64_t earliest(uint64_t a, uint64_t b)
{
	return a < b ? a : b;
}

/* ---- small helpers --------------------------------------------------------------------------- */

static uint32_t rng_next(struct fw_explore *e)
{
	uint32_t x = e->rng;

	x ^= x << 13;
	x ^= x >> 17;
	x ^= x << 5;
	e->rng = x;
	return x;
}

/* Uniform in lo..hi (inclusive); the modulo bias is below 2^-20 for the ranges used. */
static uint32_t rng_between(struct fw_explore *e, uint32_t lo, uint32_t hi)
{
	return lo + rng_next(e) % (hi - lo + 1u);
}

static uint32_t turn32_of_mdeg(int32_t mdeg)
{
	return (uint32_t)(int32_t)(((int64_t)mdeg * 4294967296ll) / 360000ll);
}

static int32_t cdeg_of_turn32(uint32_t heading)
{
	return (int32_t)(((int64_t)(int32_t)heading * 36000ll) >> 32);
}

static int16_t clamp_i16(int32_t v)
{
	return (int16_t)(v > INT16_MAX ? INT16_MAX : (v < INT16_MIN ? INT16_MIN : v));
}

/* The pose estimate, mm. */
static int32_t here_x_mm(const struct fw_explore *e)
{
	return e->motion.pose.x_um / 1000;
}

static int32_t here_y_mm(const struct fw_explore *e)
{
	return e->motion.pose.y_um / 1000;
}

static void report_pose(struct fw_explore *e)
{
	e->rep.x_mm = here_x_mm(e);
	e->rep.y_mm = here_y_mm(e);
	e->rep.heading_cdeg = cdeg_of_turn32(e->motion.pose.heading);
}

static bool clock_synced(const struct fw_robot *robot)
{
	return robot->comms.beacons >= SYNC_BEACONS_MIN;
}

/* ---- the mission's state and messages ---------------------------------------------------------- */

static int32_t motion_config_of(const struct fw_navigation_config *n, struct motion_config *out)
{
	const struct nav_geometry geom = {.wheel_radius_um = n->wheel_radius_um,
					  .wheel_base_um = n->wheel_base_um,
					  .counts_per_rev = n->counts_per_rev};

	motion_config_default(out, &geom);
	out->period_us = n->control_period_us;
	out->drive_duty = (int16_t)n->drive_duty;
	out->turn_duty = (int16_t)n->turn_duty;
	out->duty_min = (int16_t)n->duty_min;
	out->heading_tolerance = turn32_of_mdeg((int32_t)n->heading_tolerance_mdeg);
	out->stall_timeout_us = n->stall_timeout_ms * 1000u;
	return FW_OK;
}

static int32_t explore_init(struct fw_robot *robot)
{
	struct fw_explore *e = state(robot);
	struct motion_config mc;
	const struct nav_pose origin = {0, 0, 0u};

	*e = (struct fw_explore){.rng = 0x9E3779B9u ^ robot->cfg.robot_id};
	sample_store_init(&e->store);
	(void)motion_config_of(&robot->cfg.navigation, &mc);
	return motion_init(&e->motion, &robot->hal, &robot->dev.imu, &mc, &origin);
}

/* A position reply to the request awaited: the pose estimate becomes the fix. */
static void fix_take(struct fw_robot *robot, const struct msg_position_reply *r)
{
	struct fw_explore *e = state(robot);

	if (e->fix_pending == 0u || r->seq != e->fix_seq) {
		return; /* not asked for, or an old request's late reply */
	}
	if (!fw_position_on_plate(&robot->cfg, r->x_mm, r->y_mm)) {
		(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: fix (%d, %d) mm off the plate refused",
			       robot->cfg.robot_id, r->x_mm, r->y_mm);
		return; /* still pending: asked again */
	}
	/* msg_parse bounds both to +-MSG_POSITION_MM_MAX: in um they fit an int32 */
	const struct nav_pose fix = {.x_um = (int32_t)((int64_t)r->x_mm * 1000),
				     .y_um = (int32_t)((int64_t)r->y_mm * 1000),
				     .heading = turn32_of_mdeg((int32_t)r->heading_cdeg * 10)};
	motion_pose_set(&e->motion, &fix);
	e->fix_pending = 0u;
	e->located = 1u;
	e->rep.fixes++;
	report_pose(e);
}

/* A sample heard: its position joins the store; one within theta_x of the target takes it. */
static void sample_take(struct fw_robot *robot, const struct msg_sample *s)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;

	e->rep.samples_received++;
	(void)sample_store_add(&e->store, s->x_mm, s->y_mm, clamp_i16(here_x_mm(e)),
			       clamp_i16(here_y_mm(e)));
	e->rep.samples_held = e->store.count;
	e->rep.samples_dropped = e->store.dropped;
	if (e->target_valid != 0u) {
		const int32_t dx = (int32_t)s->x_mm - e->target_x_mm;
		const int32_t dy = (int32_t)s->y_mm - e->target_y_mm;
		const float theta_mm = n->theta_x_m * 1000.0f;
		if ((float)dx * (float)dx + (float)dy * (float)dy < theta_mm * theta_mm) {
			e->target_taken = 1u;
		}
	}
}

static void explore_on_message(struct fw_robot *robot, const struct link_message *raw,
			       const struct msg *m, uint64_t now_us)
{
	(void)now_us;
	if (m->type == MSG_TYPE_POSITION_REPLY && raw->sender_id == FW_BASE_STATION_ID &&
	    m->u.position_reply.robot_id == robot->cfg.robot_id) {
		fix_take(robot, &m->u.position_reply);
	} else if (m->type == MSG_TYPE_SAMPLE && raw->sender_id != robot->cfg.robot_id &&
		   raw->sender_id < robot->cfg.swarm_size) {
		sample_take(robot, &m->u.sample);
	}
}

/* Asks the base station where the robot is, again every FIX_RETRY_US while unanswered. */
static void fix_ask(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_explore *e = state(robot);
	uint8_t buf[MSG_SINGLE_MAX_BYTES];

	if (e->fix_pending == 0u) {
		return;
	}
	if (now_us >= e->fix_next_us) {
		struct msg m = {.type = MSG_TYPE_POSITION_REQUEST,
				.u.position_request = {.seq = ++e->fix_seq}};
		(void)fw_comms_send(robot, FW_BASE_STATION_ID, &m, buf, sizeof(buf), NULL);
		e->fix_next_us = now_us + FIX_RETRY_US + rng_between(e, 0u, FIX_JITTER_US);
	}
	*wake_us = earliest(*wake_us, e->fix_next_us);
}

static void fix_request(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	e->fix_pending = 1u;
	e->fix_next_us = now_us + rng_between(e, 0u, FIX_JITTER_US);
	e->fix_until_us = now_us + (uint64_t)robot->cfg.navigation.fix_timeout_ms * 1000u;
}

/* ---- phase: wait for the IMU, seed the random source ------------------------------------------- */

static int32_t boot_entry(struct fw_robot *robot, uint64_t now_us)
{
	uint8_t bytes[4] = {0u, 0u, 0u, 0u};

	(void)now_us;
	if (hal_entropy_read(&robot->hal, bytes, sizeof(bytes)) == FW_OK) {
		uint32_t seed = (uint32_t)bytes[0] | ((uint32_t)bytes[1] << 8) |
				((uint32_t)bytes[2] << 16) | ((uint32_t)bytes[3] << 24);
		state(robot)->rng ^= seed;
	}
	if (state(robot)->rng == 0u) {
		state(robot)->rng = 0x2545F491u; /* xorshift never leaves 0 */
	}
	return FW_OK;
}

static int32_t boot_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	(void)now_us;
	(void)ctx;
	return fw_devices_imu_ready(&robot->dev) ? FW_PHASE_NEXT : FW_PHASE_STAY;
}

/* ---- phase: the clock and the first fix ----------------------------------------------------------- */

static int32_t sync_entry(struct fw_robot *robot, uint64_t now_us)
{
	state(robot)->sync_until_us = now_us + SYNC_WINDOW_US;
	fix_request(robot, now_us);
	return FW_OK;
}

static int32_t sync_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);

	if (e->located != 0u && (clock_synced(robot) || now_us >= e->sync_until_us)) {
		if (!clock_synced(robot)) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING,
				       "robot %u: no time beacons, samples carry the robot's clock",
				       robot->cfg.robot_id);
		}
		return FW_PHASE_NEXT;
	}
	if (e->located == 0u && now_us >= e->fix_until_us) {
		if (e->warned == 0u) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING,
				       "robot %u: no position from the base station yet, asking on",
				       robot->cfg.robot_id);
			e->warned = 1u;
		}
		fix_request(robot, now_us); /* keep asking: without a position there is no plan */
	}
	fix_ask(robot, now_us, &ctx->wake_us);
	ctx->wake_us = earliest(ctx->wake_us, e->located != 0u ? e->sync_until_us : e->fix_until_us);
	return FW_PHASE_STAY;
}

/* ---- phase: stand still and settle ---------------------------------------------------------- */

/* Runs the manoeuvre under way: FW_PHASE_STAY while it goes on, FW_PHASE_NEXT when it ended,
 * FW_ERR_TIMEOUT when a wheel stalled (ctx->next is then the backoff), else the failure. */
static int32_t manoeuvre_run(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = motion_step(&state(robot)->motion, now_us, &ctx->wake_us);

	if (rc == FW_ERR_BUSY) {
		return FW_PHASE_STAY;
	}
	if (rc == FW_OK) {
		return FW_PHASE_NEXT;
	}
	if (rc == FW_ERR_TIMEOUT) {
		ctx->next = PH_BACKOFF;
		return FW_PHASE_NEXT;
	}
	return rc;
}

static int32_t settle_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	e->target_valid = 0u;
	return motion_stop(&e->motion, robot->cfg.navigation.settle_ms * 1000u, now_us);
}

static int32_t settle_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	return manoeuvre_run(robot, now_us, ctx);
}

/* ---- phases: record and process (missions/sampling.h) --------------------------------------------- */

static int32_t record_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	e->record_swarm_us = now_us;
	if (clock_synced(robot)) {
		(void)fw_comms_swarm_us(&robot->comms, now_us, &e->record_swarm_us);
	}
	return fw_sampling_record_begin(robot, &e->record, &e->drain_us, now_us);
}

static int32_t record_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = fw_sampling_record_poll(robot, &state(robot)->drain_us, now_us, ctx->irq_bits,
					     &ctx->wake_us);
	return rc == FW_ERR_BUSY ? FW_PHASE_STAY : (rc == FW_OK ? FW_PHASE_NEXT : rc);
}

static int32_t process_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	e->peaks_done = 0u;
	return fw_sampling_process_begin(robot, &e->proc, &e->stage, &e->record, now_us);
}

/* Mean, window, FFT (no band record: the sample carries only the band peaks), then the peaks
 * from the spectrum, each as the step's budget affords. */
static int32_t process_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);
	int32_t rc = fw_sampling_process_step(robot, &e->proc, &e->stage, &e->record, NULL,
					      &e->spectrum_exp, ctx->work);

	if (rc == FW_OK && e->peaks_done == 0u) {
		if (!work_affords(ctx->work, e->proc.bands.plan.total_bins * SAMPLING_PEAK_CYCLES_PER_BIN)) {
			rc = FW_ERR_BUSY;
		} else {
			rc = fw_sampling_band_peaks(robot->dev.imu.rec.buf, e->spectrum_exp, &e->proc.bands.plan,
						    e->peak_mant, BANDS_MAX, &e->peak_exp, ctx->work);
			e->peaks_done = rc == FW_OK ? 1u : 0u;
			e->record.ready_us = now_us;
		}
	}
	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us; /* the budget is spent: on at the next step */
		return FW_PHASE_STAY;
	}
	return rc == FW_OK ? FW_PHASE_NEXT : rc;
}

/* ---- phase: share the sample ---------------------------------------------------------------- */

static int32_t share_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	e->share_at_us = now_us + rng_between(e, 0u, SHARE_JITTER_US);
	return FW_OK;
}

static int32_t share_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);

	if (now_us < e->share_at_us) {
		ctx->wake_us = earliest(ctx->wake_us, e->share_at_us);
		return FW_PHASE_STAY;
	}
	uint8_t buf[MSG_SINGLE_MAX_BYTES];
	const int16_t x = clamp_i16(here_x_mm(e));
	const int16_t y = clamp_i16(here_y_mm(e));
	struct msg m = {.type = MSG_TYPE_SAMPLE,
			.u.sample = {.sample_index = e->sample_seq,
				     .start_us = e->record_swarm_us & 0xFFFFFFFFFFFFull,
				     .x_mm = x, .y_mm = y, .exp = e->peak_exp,
				     .modes = (uint8_t)robot->cfg.bands.count}};
	int32_t rc = FW_OK;

	for (uint32_t b = 0; b < robot->cfg.bands.count && b < MSG_SAMPLE_MODES_MAX; b++) {
		m.u.sample.mant[b] = e->peak_mant[b];
	}
	/* Without a radio the sample is kept, not shared: the fault policy made that a degradation. */
	if ((robot->dev.failed & (1u << FW_DEVICE_RADIO)) == 0u) {
		rc = fw_comms_send(robot, LINK_DEST_BROADCAST, &m, buf, sizeof(buf), NULL);
		if (rc != FW_OK) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: sample %u not shared (%d)",
				       robot->cfg.robot_id, e->sample_seq, rc);
		}
	}
	(void)sample_store_add(&e->store, x, y, x, y);
	e->sample_seq++;
	e->rep.samples_taken++;
	e->rep.samples_held = e->store.count;
	e->rep.samples_dropped = e->store.dropped;
	(void)hal_logf(&robot->hal, HAL_LOG_INFO, "robot %u: sample %u at (%d, %d) mm", robot->cfg.robot_id,
		       e->sample_seq - 1u, x, y);
	(void)now_us;
	return FW_PHASE_NEXT;
}

/* ---- phase: choose the next target (Algorithm 1 lines 13-23, eq. 6) ------------------------------ */

static void select_config_of(const struct fw_navigation_config *n, struct gp_select_config *out)
{
	*out = (struct gp_select_config){
		.kernel = {.sigma_v = n->sigma_v, .length_m = n->length_m, .sigma_n = n->sigma_n},
		.r_t_m = n->r_t_m, .r_e_m = n->r_t_m + n->r_e_margin_m, .steps = n->s_t,
		.theta_var = n->theta_var, .theta_x_m = n->theta_x_m};
}

/* Samples farther than this from x_k (in x or in y) matter to neither attempt of the selection
 * (as gp_select_job_begin reckons its reach), mm, rounded up. */
static int32_t select_reach_mm(const struct gp_select_config *c)
{
	const float r_e = (float)GP_SELECT_ATTEMPTS * c->r_e_m;
	const float r_c = (float)GP_SELECT_ATTEMPTS * c->r_t_m + c->theta_x_m;
	const float reach = (r_e > r_c ? r_e : r_c) * 1000.0f + 1.0f;
	return reach > (float)INT16_MAX ? INT16_MAX : (int32_t)reach;
}

/* The selection's first step: the arena for the job and its sample list, and the distance
 * bound that keeps at most GP_MAX_NEAR_POINTS of the store's positions. */
static int32_t select_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);
	struct gp_select_config cfg;
	void *p = NULL;

	(void)now_us;
	select_config_of(&robot->cfg.navigation, &cfg);
	e->select_stage = 0u;
	e->rep.selections++;
	int32_t rc = arena_reset(&robot->arena);
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, (uint32_t)sizeof(struct gp_select_job), 8u, &p);
		e->job = (struct gp_select_job *)p;
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, GP_MAX_NEAR_POINTS * 2u * (uint32_t)sizeof(float), 4u, &p);
		e->near_xy_m = (float *)p;
	}
	if (rc == FW_OK) {
		rc = sample_store_near_bound(&e->store, &robot->arena, here_x_mm(e), here_y_mm(e),
					     select_reach_mm(&cfg), GP_MAX_NEAR_POINTS, &e->near_bound,
					     &robot->cpu.work);
	}
	return rc;
}

/* The next step: the sample list and the job's start (restricted to the plate less the
 * margin); then the job runs, step after step. */
static int32_t select_start(struct fw_robot *robot)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;
	struct gp_select_config cfg;
	uint32_t count = 0u;

	select_config_of(n, &cfg);
	int32_t rc = sample_store_near_copy(&e->store, here_x_mm(e), here_y_mm(e),
					    select_reach_mm(&cfg), e->near_bound, GP_MAX_NEAR_POINTS,
					    e->near_xy_m, &count, &robot->cpu.work);
	e->rep.last_xk_x_um = e->motion.pose.x_um;
	e->rep.last_xk_y_um = e->motion.pose.y_um;
	e->rep.last_store_count = e->store.count;
	if (rc == FW_OK) {
		rc = gp_select_job_begin(e->job, &cfg, &robot->arena, (float)e->motion.pose.x_um * 1e-6f,
					 (float)e->motion.pose.y_um * 1e-6f, e->near_xy_m, count);
	}
	if (rc == FW_OK) {
		const float m = (float)n->edge_margin_mm * 0.001f;
		rc = gp_select_job_region(e->job, m, m, (float)n->plate_x_mm * 0.001f - m,
					  (float)n->plate_y_mm * 0.001f - m);
	}
	if (rc == FW_OK && e->near_bound != UINT32_MAX) {
		(void)hal_logf(&robot->hal, HAL_LOG_INFO, "robot %u: %u samples held, the nearest %u used",
			       robot->cfg.robot_id, e->store.count, count);
	}
	e->select_stage = 1u;
	return rc;
}

static int32_t select_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);
	struct gp_target t;

	if (e->select_stage == 0u) {
		int32_t rc = select_start(robot);
		ctx->wake_us = now_us;
		return rc == FW_OK ? FW_PHASE_STAY : rc;
	}
	int32_t rc = gp_select_job_step(e->job, ctx->work);
	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us;
		return FW_PHASE_STAY;
	}
	rc = gp_select_job_finish(e->job, &t);
	e->rep.last_status = rc;
	if (rc != FW_OK && rc != FW_ERR_NOT_FOUND) {
		return rc;
	}
	e->rep.last_max_variance = t.max_variance;
	e->rep.last_n_train = t.n_train;
	e->rep.last_attempt = t.attempt;
	if (rc == FW_ERR_NOT_FOUND) {
		e->rep.done = 1u;
		(void)hal_logf(&robot->hal, HAL_LOG_INFO,
			       "robot %u: no target left (largest variance %d ppm), exploration done",
			       robot->cfg.robot_id, (int32_t)(t.max_variance * 1e6f));
		return FW_PHASE_DONE;
	}
	e->rep.last_variance = t.variance;
	e->target_x_mm = (int32_t)(t.x_m * 1000.0f + (t.x_m >= 0.0f ? 0.5f : -0.5f));
	e->target_y_mm = (int32_t)(t.y_m * 1000.0f + (t.y_m >= 0.0f ? 0.5f : -0.5f));
	e->rep.target_x_mm = e->target_x_mm;
	e->rep.target_y_mm = e->target_y_mm;
	e->target_valid = 1u;
	e->target_taken = 0u;
	e->avoid_count = 0u;
	e->target_legs = 0u;
	return FW_PHASE_NEXT;
}

/* ---- navigation ------------------------------------------------------------------------------- */

/* The target relative to the pose estimate: heading to it and distance (um). */
static void target_bearing(const struct fw_explore *e, uint32_t *heading, uint32_t *distance_um)
{
	const int32_t dx = e->target_x_mm * 1000 - e->motion.pose.x_um;
	const int32_t dy = e->target_y_mm * 1000 - e->motion.pose.y_um;

	*heading = trig_atan2_turn32(dy, dx);
	*distance_um = trig_hypot_u32(dx, dy);
}

/*
 * What each ToF sensor sees within avoid_range_mm that is not the rim where the pose estimate
 * says the rim is: an obstacle. A reading too near to range (the sensor's min-range status) is
 * as near as can be.
 */
static bool obstacle_seen(struct fw_robot *robot, uint64_t now_us)
{
	const struct fw_navigation_config *n = &robot->cfg.navigation;
	const struct nav_pose *pose = &state(robot)->motion.pose;
	const uint32_t half_fov = turn32_of_mdeg(EXPLORE_TOF_HALF_FOV_MDEG);
	int32_t c;
	int32_t s;

	trig_sincos_q30(pose->heading, &c, &s);
	for (uint8_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		struct tof_reading r;
		if (tof_array_reading_get(&robot->dev.tof, i, now_us, &r) != FW_OK) {
			continue;
		}
		uint32_t range_mm;
		if (r.valid != 0u) {
			range_mm = r.range_mm;
		} else if (r.status == TOF_READING_TOO_NEAR &&
			   now_us - r.time_us <= robot->dev.tof.cfg.stale_after_us) {
			range_mm = 0u;
		} else {
			continue;
		}
		if (range_mm >= n->avoid_range_mm) {
			continue;
		}
		/* the sensor's place and axis: sensor 0 left, 1 centre, 2 right */
		const int64_t side = (int64_t)(1 - (int32_t)i) * EXPLORE_TOF_SIDE_UM;
		const int64_t ahead = EXPLORE_TOF_AHEAD_UM;
		const int32_t sx = pose->x_um + (int32_t)((ahead * c - side * s) >> 30);
		const int32_t sy = pose->y_um + (int32_t)((ahead * s + side * c) >> 30);
		const uint32_t axis = pose->heading +
				      turn32_of_mdeg((1 - (int32_t)i) * EXPLORE_TOF_ANGLE_MDEG);
		const uint32_t rim_um = nav_rim_range_um(sx, sy, axis, half_fov, n->plate_x_mm * 1000u,
							 n->plate_y_mm * 1000u);
		if ((uint64_t)range_mm * 1000u + (uint64_t)n->rim_tolerance_mm * 1000u >= rim_um) {
			continue; /* the rim, where the robot expects it */
		}
		return true;
	}
	return false;
}

/* A manoeuvre that drives: an obstacle or a target taken ends it early. */
static int32_t drive_run(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;

	if (e->target_taken != 0u) {
		int32_t rc = motion_halt(&e->motion);
		(void)hal_logf(&robot->hal, HAL_LOG_INFO, "robot %u: target (%d, %d) mm taken, replanning",
			       robot->cfg.robot_id, e->target_x_mm, e->target_y_mm);
		e->rep.replans++;
		e->replan = 1u;
		ctx->next = PH_LOCATE;
		return rc == FW_OK ? FW_PHASE_NEXT : rc;
	}
	if (obstacle_seen(robot, now_us)) {
		int32_t rc = motion_halt(&e->motion);
		e->rep.avoidances++;
		e->avoid_count++;
		e->leg_avoided = 1u;
		if (e->avoid_count >= n->avoid_max) {
			(void)hal_logf(&robot->hal, HAL_LOG_INFO,
				       "robot %u: %u avoidances toward (%d, %d) mm, replanning",
				       robot->cfg.robot_id, e->avoid_count, e->target_x_mm, e->target_y_mm);
			e->rep.replans++;
			e->replan = 1u;
			ctx->next = PH_LOCATE;
		} else {
			ctx->next = PH_AVOID_TURN;
		}
		return rc == FW_OK ? FW_PHASE_NEXT : rc;
	}
	return manoeuvre_run(robot, now_us, ctx);
}

static bool target_reached(const struct fw_robot *robot)
{
	uint32_t heading = 0u;
	uint32_t distance_um = 0u;

	target_bearing(&robot->m.explore, &heading, &distance_um);
	return distance_um <= robot->cfg.navigation.arrive_mm * 1000u;
}

static int32_t aim_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);
	uint32_t heading = 0u;
	uint32_t distance_um = 0u;

	if (target_reached(robot)) {
		return FW_OK; /* nothing to drive: the step goes to the fix */
	}
	target_bearing(e, &heading, &distance_um);
	return motion_turn_to(&e->motion, heading, now_us);
}

static int32_t aim_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	if (state(robot)->motion.state == MOTION_IDLE && target_reached(robot)) {
		ctx->next = PH_LOCATE;
		return FW_PHASE_NEXT;
	}
	return manoeuvre_run(robot, now_us, ctx);
}

static int32_t drive_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);
	uint32_t heading = 0u;
	uint32_t distance_um = 0u;

	target_bearing(e, &heading, &distance_um);
	if (e->leg_active == 0u) {
		e->leg_active = 1u;
		e->leg_avoided = 0u;
		e->leg_x_um = e->motion.pose.x_um;
		e->leg_y_um = e->motion.pose.y_um;
		e->leg_drive_um = 0u;
	}
	e->leg_drive_um += distance_um;
	return motion_drive(&e->motion, distance_um, now_us);
}

static int32_t drive_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	return drive_run(robot, now_us, ctx);
}

static int32_t avoid_turn_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	/* U(-pi, pi): every turn32 value is one angle of the turn, equally likely */
	return motion_turn_to(&e->motion, e->motion.pose.heading + rng_next(e), now_us);
}

static int32_t avoid_turn_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	return manoeuvre_run(robot, now_us, ctx);
}

/* How far the robot can drive along `heading` from its pose estimate and stay within the
 * plate less the edge margin (um; 0 when it is outside already). */
static uint32_t room_ahead_um(const struct fw_robot *robot, uint32_t heading)
{
	const struct fw_navigation_config *n = &robot->cfg.navigation;
	const struct nav_pose *pose = &robot->m.explore.motion.pose;
	const int64_t lo = (int64_t)n->edge_margin_mm * 1000;
	const int64_t hi[2] = {(int64_t)n->plate_x_mm * 1000 - lo, (int64_t)n->plate_y_mm * 1000 - lo};
	const int64_t at[2] = {pose->x_um, pose->y_um};
	int32_t dir[2];
	uint64_t room = UINT32_MAX;

	trig_sincos_q30(heading, &dir[0], &dir[1]);
	for (uint32_t a = 0; a < 2u; a++) {
		if (at[a] < lo || at[a] > hi[a]) {
			return 0u;
		}
		uint64_t t = UINT32_MAX;
		if (dir[a] > 0) {
			t = (uint64_t)(((hi[a] - at[a]) << 30) / dir[a]);
		} else if (dir[a] < 0) {
			t = (uint64_t)(((at[a] - lo) << 30) / -(int64_t)dir[a]);
		}
		room = t < room ? t : room;
	}
	return (uint32_t)(room > UINT32_MAX ? UINT32_MAX : room);
}

static int32_t avoid_drive_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;
	uint32_t d_um = rng_between(e, n->avoid_drive_min_mm, n->avoid_drive_max_mm) * 1000u;
	const uint32_t room = room_ahead_um(robot, e->motion.pose.heading);

	return motion_drive(&e->motion, d_um < room ? d_um : room, now_us);
}

static int32_t avoid_drive_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	return drive_run(robot, now_us, ctx); /* done: the table's next, the aim (resume) */
}

/* ---- phase: a stuck event; back off ---------------------------------------------------------- */

static int32_t backoff_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;

	e->rep.stuck_events++;
	e->stuck_run++;
	e->replan = 1u;
	report_pose(e);
	(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: stuck at (%d, %d) mm (%u in a row)",
		       robot->cfg.robot_id, e->rep.x_mm, e->rep.y_mm, e->stuck_run);
	if (e->stuck_run >= n->stuck_max) {
		(void)hal_logf(&robot->hal, HAL_LOG_ERROR, "robot %u: stuck %u times in a row, giving up",
			       robot->cfg.robot_id, e->stuck_run);
		(void)motion_halt(&e->motion);
		return FW_ERR_TIMEOUT;
	}
	return motion_reverse(&e->motion, n->backoff_mm * 1000u, now_us);
}

static int32_t backoff_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = motion_step(&state(robot)->motion, now_us, &ctx->wake_us);

	if (rc == FW_ERR_BUSY) {
		return FW_PHASE_STAY;
	}
	/* backed off, or stalled again: either way the fix comes next, then a new plan */
	return rc == FW_OK || rc == FW_ERR_TIMEOUT ? FW_PHASE_NEXT : rc;
}

/* ---- phase: where am I? ------------------------------------------------------------------------ */

static int32_t locate_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_explore *e = state(robot);

	fix_request(robot, now_us);
	/* the motors are off: a manoeuvre ended, or was halted */
	return e->motion.state == MOTION_IDLE ? FW_OK : motion_halt(&e->motion);
}

/* After a leg: did it move the robot? A leg without avoidances that should have moved it and
 * did not is a stuck event. */
static bool leg_stuck(struct fw_explore *e)
{
	if (e->leg_active == 0u) {
		return false;
	}
	e->leg_active = 0u;
	e->rep.legs++;
	e->target_legs++;
	if (e->leg_avoided != 0u || e->leg_drive_um < STUCK_LEG_MIN_UM) {
		return false;
	}
	const uint32_t moved = trig_hypot_u32(e->motion.pose.x_um - e->leg_x_um,
					      e->motion.pose.y_um - e->leg_y_um);
	return moved < e->leg_drive_um / 4u;
}

static int32_t locate_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_explore *e = state(robot);
	const struct fw_navigation_config *n = &robot->cfg.navigation;

	if (e->fix_pending != 0u) {
		if (now_us < e->fix_until_us) {
			fix_ask(robot, now_us, &ctx->wake_us);
			ctx->wake_us = earliest(ctx->wake_us, e->fix_until_us);
			return FW_PHASE_STAY;
		}
		e->fix_pending = 0u;
		e->rep.fix_timeouts++;
		(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: no fix, odometry goes on",
			       robot->cfg.robot_id);
	}
	report_pose(e);
	if (leg_stuck(e)) {
		ctx->next = PH_BACKOFF;
		return FW_PHASE_NEXT;
	}
	if (e->replan != 0u || e->target_valid == 0u) {
		e->replan = 0u;
		ctx->next = PH_SELECT;
		return FW_PHASE_NEXT;
	}
	uint32_t heading = 0u;
	uint32_t distance_um = 0u;
	target_bearing(e, &heading, &distance_um);
	if (distance_um > n->arrive_mm * 1000u && e->target_legs < n->legs_max) {
		ctx->next = PH_AIM;
		return FW_PHASE_NEXT;
	}
	e->stuck_run = 0u;
	ctx->next = PH_SETTLE; /* arrived (or as near as legs_max legs get): sample here */
	return FW_PHASE_NEXT;
}

/* ---- the table -------------------------------------------------------------------------------------- */

#define NEEDS_IMU FW_NEEDS(FW_DEVICE_IMU)

static const struct fw_phase explore_phases[] = {
	[PH_IMU_BOOT] = {.name = "imu_boot", .needs = NEEDS_IMU, .next = PH_SYNC,
			 .entry = boot_entry, .step = boot_step},
	[PH_SYNC] = {.name = "sync", .needs = FW_NEEDS(FW_DEVICE_RADIO), .next = PH_SETTLE,
		     .entry = sync_entry, .step = sync_step},
	[PH_SETTLE] = {.name = "settle", .needs = NEEDS_IMU, .next = PH_RECORD,
		       .entry = settle_entry, .step = settle_step},
	[PH_RECORD] = {.name = "record", .needs = NEEDS_IMU, .next = PH_PROCESS,
		       .entry = record_entry, .step = record_step},
	[PH_PROCESS] = {.name = "process", .needs = 0u, .next = PH_SHARE, .entry = process_entry,
			.step = process_step},
	[PH_SHARE] = {.name = "share", .needs = 0u, .next = PH_SELECT, .entry = share_entry,
		      .step = share_step},
	[PH_SELECT] = {.name = "select", .needs = 0u, .next = PH_AIM, .entry = select_entry,
		       .step = select_step},
	/* The ToF sensors range through the whole navigation step (a drive forward is what looks
	 * for obstacles; ranging stays on between its legs, turns and fixes: every stop of the
	 * sensors waits out the measurement in flight), and are off while the robot samples. */
	[PH_AIM] = {.name = "aim", .needs = NEEDS_IMU, .next = PH_DRIVE, .ranging = true,
		    .entry = aim_entry, .step = aim_step},
	[PH_DRIVE] = {.name = "drive", .needs = NEEDS_IMU, .next = PH_LOCATE, .ranging = true,
		      .entry = drive_entry, .step = drive_step},
	[PH_AVOID_TURN] = {.name = "avoid_turn", .needs = NEEDS_IMU, .next = PH_AVOID_DRIVE,
			   .ranging = true, .entry = avoid_turn_entry, .step = avoid_turn_step},
	[PH_AVOID_DRIVE] = {.name = "avoid_drive", .needs = NEEDS_IMU, .next = PH_AIM,
			    .ranging = true, .entry = avoid_drive_entry, .step = avoid_drive_step},
	[PH_BACKOFF] = {.name = "backoff", .needs = NEEDS_IMU, .next = PH_LOCATE, .ranging = true,
			.entry = backoff_entry, .step = backoff_step},
	[PH_LOCATE] = {.name = "locate", .needs = 0u, .next = PH_SETTLE, .ranging = true,
		       .entry = locate_entry, .step = locate_step},
};

const struct fw_mission fw_mission_explore = {
	.name = "explore",
	.phases = explore_phases,
	.phase_count = sizeof(explore_phases) / sizeof(explore_phases[0]),
	.init = explore_init,
	.on_message = explore_on_message,
};

/* ---- debug probes ---------------------------------------------------------------------------------- */

static bool is_explorer(const struct fw_robot *robot)
{
	/* the inspect mission's rovers explore with this state (missions/inspect.h) */
	return robot != NULL && robot->magic == FW_ROBOT_MAGIC &&
	       (robot->cfg.mission == FW_MISSION_EXPLORE ||
		(robot->cfg.mission == FW_MISSION_INSPECT && robot->cfg.robot_id != INSPECT_REFERENCE_ID));
}

int32_t fw_explore_report_get(const struct fw_robot *robot, struct fw_explore_report *report)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || report == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (!is_explorer(robot)) {
		return FW_ERR_STATE;
	}
	*report = robot->m.explore.rep;
	const struct nav_pose *pose = &robot->m.explore.motion.pose;
	report->x_mm = pose->x_um / 1000;
	report->y_mm = pose->y_um / 1000;
	report->heading_cdeg = cdeg_of_turn32(pose->heading);
	return FW_OK;
}

int32_t fw_explore_sample_get(const struct fw_robot *robot, uint32_t index, int16_t *x_mm,
			      int16_t *y_mm)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || x_mm == NULL || y_mm == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (!is_explorer(robot)) {
		return FW_ERR_STATE;
	}
	if (index >= robot->m.explore.store.count) {
		return FW_ERR_INVALID_ARG;
	}
	*x_mm = robot->m.explore.store.xy_mm[index][0];
	*y_mm = robot->m.explore.store.xy_mm[index][1];
	return FW_OK;
}
